"""The epilogs of `pfcgen --help` and of every command's help: examples (each a command line
that parses; tests/test_cli_help.py checks them) and the configuration the command reads, the
config sections listed from the schema (sim/config.py's SCHEMA), so the help cannot fall behind.
"""
from __future__ import annotations

import argparse
import textwrap

from ..sim.config import SCHEMA

# command -> example command lines, each with a comment (shown as "  # comment" above it)
EXAMPLES = {
    "pfcgen": [
        ("derive and compile the bundled robots", "pfcgen generate --robot delta --robot ur5"),
        ("", "pfcgen build"),
        ("run the paper's first experiment; the log in three formats", "pfcgen simulate free-space "
         "--out out/run.npz --out out/run.mcap --out out/run.parquet"),
        ("the robot's parameters and workspace", "pfcgen info --robot ur5"),
    ],
    "generate": [
        ("the bundled DELTA robot and UR5 arm into generated/", "pfcgen generate --robot delta --robot ur5"),
        ("a URDF arm: its tool link, 6 joints, a name for its C symbols",
         "pfcgen generate --robot my_arm.urdf --tool tool0 --name my_arm"),
        ("into another folder (later commands find it through PFCGEN_GENERATED)",
         "pfcgen generate --robot delta --out /tmp/gen"),
    ],
    "build": [
        ("every generated robot", "pfcgen build"),
        ("one robot, another compiler and optimisation", "pfcgen build --robot ur5 --cc clang --opt=-O3"),
    ],
    "info": [
        ("the DELTA's parameters and workspace", "pfcgen info"),
        ("an arm's joints, limits and workspace as JSON", "pfcgen info --robot ur5 --json"),
    ],
    "simulate": [
        ("free-space tracking of the DELTA, log and figures", "pfcgen simulate free-space --out out/run.npz "
         "--plot out/figures"),
        ("the compliance experiment of the UR5 as ROS 2 messages (Foxglove, PlotJuggler, ros2 bag)",
         "pfcgen simulate compliance --robot ur5 --out out/ur5.mcap --quiet"),
        ("press the UR5's disc at 10 N along an unknown tilted pipe (force mode), beside compliance mode",
         "pfcgen simulate polishing --robot ur5 --plot out/polishing"),
        ("a config file of your own, the summary as JSON, the log for pandas",
         "pfcgen simulate compliance --config runtime/configs/compliance_position_mode.toml "
         "--out out/run.parquet --json"),
        ("the whole loop in one call into C (the same log)", "pfcgen simulate free-space --engine c --quiet"),
    ],
    "embed": [
        ("a standalone C folder of the DELTA's free-space run, then build and run it",
         "pfcgen embed out/embed --robot delta"),
        ("the UR5's compliance run, 2 s of it", "pfcgen embed out/embed_ur5 --robot ur5 --experiment compliance "
         "--duration 2"),
        ("code size and stack use per target of a folder built with `make -C out/embed analysis`",
         "pfcgen embed out/embed --report --json"),
    ],
    "bench": [
        ("a smoke run of the DELTA", "pfcgen bench --quick --robot delta"),
        ("every robot, the results as JSON into a file", "pfcgen bench --json --out out/bench.json"),
    ],
    "sweep": [
        ("the shipped notch study on a local Dask cluster of 2 workers",
         "pfcgen sweep runtime/configs/study_notch_displacement.toml --out out/sweeps/notch --workers 2"),
        ("on a running scheduler, failed runs again",
         "pfcgen sweep my_study.toml --out out/sweeps/mine --scheduler tcp://127.0.0.1:8786 --redo-failed"),
    ],
    "fmu": [
        ("the DELTA's controller as an FMI 3.0 co-simulation FMU", "pfcgen fmu out/fmu/controller.fmu --fmi 3"),
        ("the simulated UR5 (plant and plate contact) as an FMI 2.0 FMU",
         "pfcgen fmu out/fmu/ur5_plant.fmu --plant --robot ur5 --experiment compliance"),
    ],
}

RUN_CONFIG = ("--config FILE.toml overrides the experiment's defaults; every section and key is optional,\n"
              "an unknown one is an error. Sections and keys:")
CONFIG = {  # command -> what it reads besides its options (None: the run config's sections follow)
    "pfcgen": "Configuration: `pfcgen simulate --help` lists the run config's sections (TOML); `pfcgen COMMAND\n"
              "--help` shows each command's options, examples and what it reads.",
    "generate": "Configuration: no config file; the output folder is --out, else $PFCGEN_GENERATED, a checkout's\n"
                "generated/, else ~/.cache/pfcgen/generated.",
    "build": "Configuration: no config file; the generated folder as for generate ($PFCGEN_GENERATED), the\n"
             "compiler --cc, else $CC, else gcc.",
    "info": "Configuration: no config file; reads generated/<robot>/ (its meta data and library).",
    "bench": "Configuration: no config file; each experiment's defaults.",
    "sweep": "Configuration: the study TOML: [study] (experiment, robot, config, metrics), [base.<section>]\n"
             "(run config sections, applied after the study's config file) and [[axis]] tables (key =\n"
             "\"section.key\" or \"section.key[i]\" of the run config). The run config's sections are those\n"
             "of `pfcgen simulate --help`.",
    "simulate": None, "embed": None, "fmu": None,
}


def schema_text() -> str:
    """'  [section]  key (what it takes), ...' for every section of the run config's schema."""
    lines = []
    for section, keys in SCHEMA.items():
        body = ", ".join(f"{k} ({(check.__doc__ or '').strip() or 'see the docs'})" for k, check in keys.items())
        lines += textwrap.wrap(body, 100, initial_indent=f"  [{section}]".ljust(16), subsequent_indent=" " * 16)
    return "\n".join(lines)


def epilog(command: str) -> str:
    ex = []
    for comment, line in EXAMPLES[command]:
        ex += ([f"  # {comment}"] if comment else []) + [f"  {line}"]
    config = CONFIG[command] or f"Configuration: {RUN_CONFIG}\n{schema_text()}"
    return "Examples:\n" + "\n".join(ex) + "\n\n" + config


def apply(ap: argparse.ArgumentParser, sub) -> None:
    """Examples and configuration into the epilog of the parser and of each command in `sub` (and
    the command's one-line help as its description)."""
    helps = {a.dest: a.help for a in sub._choices_actions}  # a command's one-line help heads its own
    for name, p in [("pfcgen", ap), *sub.choices.items()]:
        if p.description is None and name in helps:
            p.description = helps[name]
        p.formatter_class = argparse.RawDescriptionHelpFormatter
        p.epilog = epilog(name)

/* pfc_path.h - change the path table of pfc_step between two control steps: swap to another
 * path, extend an open path behind its end, drop the segments already passed (a ring buffer).
 *
 * Portable C99, no allocation, no OS calls, no global state: every function works in place on
 * the caller's buffers (the same arrays the generated pfc_step / pfc_init read as path_knots,
 * path_arclen, path_coeffs, path_info and, for robots with orientation, path_quat), in O(NSEG_MAX)
 * at most. Call them between two steps, never during one. The table format is that of
 * runtime/path.py (Path.table()): knots padded increasing behind theta_end (theta_end + 1, + 2,
 * ...), arc lengths padded with the last one, coefficients with zeros; theta and the arc lengths
 * are absolute (a window of a longer path keeps its values), so the state x (theta*, eta1) stays
 * valid across an extension and a drop.
 *
 * A swap also needs the state re-initialised at the new path: pfc_path_swap_state below, from
 * what pfc_init and a trial pfc_step on the new table give (the Python runtime's
 * Controller.set_path does the same in the same order; tests/test_path_changes.py checks both
 * give the same state bit for bit):
 *   1. pfc_path_ambiguous(new, y, margin)        -> refuse (PFC_PATH_E_AMBIGUOUS) if nonzero
 *   2. x0 = pfc_init(q, p_ctrl, new table)       -> refuse (PFC_PATH_E_INIT) if its status != 0
 *   3. trial pfc_step(q, dq, f, x_trial, ref, ..., new table) with x_trial = x with theta*, eta1
 *      from x0 (e_perp the old one)              -> pfc_path_swap_verdict(diag alpha, status)
 *   4. pfc_path_swap_state(x, x0, diag e_par, policy) and keep the new table; on any refusal keep
 *      the old table and x (double-buffer the table: prepare the new one in a spare buffer and
 *      pfc_path_copy it only after the verdict).
 */
#ifndef PFC_PATH_H
#define PFC_PATH_H

#define PFC_PATH_NCOEF 15 /* per segment: 3 axes x 5 powers, [15 s + 5 axis + j] */
#define PFC_PATH_NQUAT 20 /* per segment: 4 quaternion components x 5 powers */
#ifndef PFC_PATH_INFO_SIZE /* else from pfcgen.h (the loop core includes both): the same layout, checked */
#define PFC_PATH_INFO_SIZE 5 /* n_seg, closed, theta_0, theta_end, length */
#define PFC_PATH_INFO_N_SEG 0
#define PFC_PATH_INFO_CLOSED 1
#define PFC_PATH_INFO_THETA_0 2
#define PFC_PATH_INFO_THETA_END 3
#define PFC_PATH_INFO_LENGTH 4
#else
typedef char pfc_path_info_layout_check[(PFC_PATH_INFO_SIZE == 5 && PFC_PATH_INFO_N_SEG == 0 && PFC_PATH_INFO_CLOSED == 1 &&
                                         PFC_PATH_INFO_THETA_0 == 2 && PFC_PATH_INFO_THETA_END == 3 &&
                                         PFC_PATH_INFO_LENGTH == 4) ? 1 : -1];
#endif

/* The state layout's first entries (codegen/layout.py state_layout): theta*, e_perp (3), eta1,
 * then the integrators and impedance states. Checked against pfcgen.h where it is included first. */
#define PFC_PATH_X_THETA_STAR 0
#define PFC_PATH_X_E_PERP 1
#define PFC_PATH_X_ETA1 4
#define PFC_PATH_X_FIRST_INTEGRATOR 5
#ifdef PFC_X_THETA_STAR
typedef char pfc_path_x_layout_check[(PFC_X_THETA_STAR == PFC_PATH_X_THETA_STAR && PFC_X_E_PERP == PFC_PATH_X_E_PERP &&
                                      PFC_X_ETA1 == PFC_PATH_X_ETA1 && PFC_X_Z == PFC_PATH_X_FIRST_INTEGRATOR) ? 1 : -1];
#endif

/* set_path's policy for the integrators and impedance states */
#define PFC_PATH_KEEP 0  /* z, w, dw (and z_r, w_r, dw_r) stay */
#define PFC_PATH_RESET 1 /* they are set to zero, as after pfc_init */

/* The old e_perp is continued unless it is within this angle of the new tangent: sin(30 deg) */
#define PFC_PATH_FRAME_KEEP_SIN 0.5

/* Return bits (0: done). On any nonzero return the table and the state are unchanged. */
#define PFC_PATH_E_ARG 1         /* a NULL pointer, a size out of range */
#define PFC_PATH_E_FULL 2        /* the result would have more than nseg_max segments */
#define PFC_PATH_E_TABLE 4       /* non-finite values, knots not increasing, rows that do not join the table */
#define PFC_PATH_E_CLOSED 8      /* extend or drop on a closed path */
#define PFC_PATH_E_IN_USE 16     /* extend would replace the segment theta* is in, or one behind it */
#define PFC_PATH_E_AMBIGUOUS 32  /* swap: a second projection less than `margin` farther */
#define PFC_PATH_E_OUTSIDE 64    /* swap: trial step with alpha >= alpha_max or a fault bit */
#define PFC_PATH_E_INIT 128      /* swap: pfc_init reported a nonzero status */

/* One path table: the caller's arrays, each sized for nseg_max segments (knots and arclen
 * nseg_max + 1, coeffs 15 nseg_max, info 5, quat 20 nseg_max or NULL without orientation). */
struct pfc_path_table {
  double *knots, *arclen, *coeffs, *info, *quat;
  int nseg_max;
};

/* Number of used segments: path_info[0]'s integer part, 0 below 1 (or NaN), at most nseg_max */
int pfc_path_n_seg(const struct pfc_path_table *t);

/* Swap, the table part: dst = src (both with the same nseg_max; quat both or neither), after
 * checking src (finite, knots increasing, 1 <= n_seg <= nseg_max). */
int pfc_path_copy(struct pfc_path_table *dst, const struct pfc_path_table *src);

/* Extend an open path: replace the segments from index `first` on by n_new segments given as
 * rows (knots[n_new + 1], arclen[n_new + 1], coeffs[15 n_new], quat[20 n_new] or NULL), as
 * runtime/path.py Path.extend computes them (Path.rows_after). The rows must join the table:
 * knots[0] and arclen[0] equal the table's at `first` (bit for bit), first <= n_seg. Refused if
 * the segment of theta_star is at or after `first` (PFC_PATH_E_IN_USE) or if first + n_new >
 * nseg_max (PFC_PATH_E_FULL: drop the passed segments first). */
int pfc_path_extend(struct pfc_path_table *t, double theta_star, int first, int n_new, const double *knots,
                    const double *arclen, const double *coeffs, const double *quat);

/* Ring buffer: drop the segments more than `keep` segments before theta_star's (shift the table
 * down; theta and arc lengths keep their absolute values). Writes the number dropped to *dropped
 * (may be NULL). Equal to runtime/path.py Path.drop_before(theta_star, keep).table(). */
int pfc_path_drop(struct pfc_path_table *t, double theta_star, int keep, int *dropped);

/* Index of the segment containing theta (as the generated lookup: clamped to the used ones). */
int pfc_path_segment_of(const struct pfc_path_table *t, double theta);

/* Swap step 1: 1 if the distance from y to the path has a second local minimum (over
 * `samples` evenly spread samples per segment, as Path.projection_candidates) less than margin
 * farther than the nearest and more than 4 samples of the longest segment away from it, else 0
 * (-1 on bad arguments). */
int pfc_path_ambiguous(const struct pfc_path_table *t, const double y[3], double margin, int samples);

/* Swap step 3: PFC_PATH_E_INIT if init_status != 0, PFC_PATH_E_OUTSIDE if the trial step's
 * status has a bit of fault_mask or its alpha is not below alpha_max, else 0. */
int pfc_path_swap_verdict(double init_status, double trial_alpha, double trial_status, unsigned long fault_mask,
                          double alpha_max);

/* Swap step 4: the state on the new path. x (x_size entries) in place: theta* and eta1 from x0
 * (pfc_init on the new table), e_perp kept when its component normal to the new tangent e_par
 * has at least PFC_PATH_FRAME_KEEP_SIN length (the next step's (46) projects it), else x0's
 * (39); with PFC_PATH_RESET the entries from PFC_PATH_X_FIRST_INTEGRATOR on are zeroed.
 * Returns 1 if the frame was continued, 0 if re-initialised by (39), -1 on bad arguments. */
int pfc_path_swap_state(double *x, int x_size, const double *x0, const double e_par[3], int policy);

#endif /* PFC_PATH_H */

"""Your own controller in a scenario: a joint-space PD law against the paper's eq. (54) on L1.

``build_scenario`` and ``run_scenario`` take ``controller=``: any Drake
System with an output port ``tau`` (6 joint torques, N m) whose input ports
are named after the signals the scenario's diagram carries. Each input is
fed by name (``drake_flexloop.systems.assembly.add_feedback``):

* the mu-tip estimator: ``rho_mu``, ``rho_mu_dot``, ``rho``, ``rho_dot``;
* the sensors: ``theta``, ``theta_dot`` (6, rad, rad/s), ``strain``,
  ``strain_rate`` (the gauges of links 4 and 5);
* the reference: ``rho_d``, ``rhodot_d``, ``rhoddot_d`` (3 each: m, m, rad
  and their rates).

A controller declares only the ports it reads; an input that nothing
provides, or a missing ``tau``, is a ValueError naming the port. The
logging, the summary (whose ``controller`` is the class name) and the
figures are those of the paper's controller; an output port ``tau_hat``
(3: N, N, N m) is logged too when the controller has one (without it the
figures leave out the static "desired" tip deflections of eq. 47).

The law here is the simplest one a rig like this is usually run with: an
independent PD loop on each of the six joints, towards the joint angles
that put the *rigid* loop on the desired pose,

    theta_d = F_r^-1(rho_d)                (both arms' rigid inverse kinematics)
    tau     = K_p wrap(theta_d - theta) - K_d theta_dot

with no feedforward (K_p in N m/rad, K_d in N m s/rad, the same on every
joint). Actuator and encoder sit at the same joint, so with continuous
sensors the law is passive from tau to theta_dot and stable for any
K_p, K_d > 0; but it controls the joint angles, not the payload: what the
links bend moves the payload off the path uncorrected, and without
feedforward the joints lag the path. The paper's eq. (54) instead closes
the loop on the mu-tip rho_mu, which sees the deflections.

The gains (K_p = 300 N m/rad on both sensor options; K_d depends on them):

* ideal sensors: K_d = 8 N m s/rad. The only limit is the scenario's fixed
  1 ms RK3 step, which goes unstable at K_d = 50 N m s/rad.
* sampled sensors (the rig file's, ``models/rig.yaml``): K_d = 3 N m s/rad.
  The rate the D term multiplies is no longer theta_dot but the 4096-count
  encoders differenced over the 1 ms sample and low-passed at 50 Hz
  (``sensors.encoder_rate_filter_cutoff``), and the torque is computed from
  the previous sample and held for one: the D term acts on a late rate.
  The runs that diverge do so at about 75 Hz, joint 4 swinging with links
  B4 and B5; there the 50 Hz low-pass lags by about 56 degrees and the
  sampling (the reading held, differenced over one sample, the torque a
  sample late and held) by about 65, so the rate arrives more than 90
  degrees late and the D term feeds that mode instead of damping it. More
  K_d than the rig's 1 % structural damping absorbs makes it grow: at
  K_p = 300 N m/rad the loop runs the 4 s at K_d = 6 (its tip deflection
  already 28 mm, against 11 mm at K_d <= 5.5) and diverges at K_d = 6.5
  (at 0.94 s), 7 (0.77 s) and 8 (0.59 s; 8 was this example's default for
  both options, measured before the rig file had the rate low-pass: without
  it the limit is about twice as high, K_d = 11 runs and 14 diverges). The
  rate is also noisy: one encoder count (1.5 mrad) in 1 ms is a 1.5 rad/s
  step of the differenced rate, about a quarter of that after the
  low-pass, and K_d times it is torque chatter. K_d = 3 sits at half the
  limit, passes less of that chatter, and tracks as K_d = 5 does (19.4 mm
  RMS, 11 mm of tip deflection); a larger K_p lowers the limit further
  (K_d = 5 diverges at K_p = 600 N m/rad).

A run that the divergence guard stops (e.g. ``--sensors sampled --kd 8``)
ends with one line on stderr, saying so, and exit status 1.

This script runs both on the x-translation L1 (``diagrams/x_translation_c050.yaml``,
the design plant, ideal sensors unless ``--sensors sampled``), prints a
table of the payload errors and tip deflections, and writes
``own_controller.png``: the payload x, y, phi of both runs against the
desired path, and their tip deflections.

    python examples/own_controller.py [--kp KP] [--kd KD] [--sensors ideal|sampled]
                                      [--duration T] [--out DIR] [--quick]

``--quick`` (or DRAKE_FLEXLOOP_QUICK=1) simulates 0.5 s instead of the
scenario's 4 s.
"""

import argparse
import os
import sys
from pathlib import Path

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from drake_flexloop.experiments.guard import SimulationDiverged
from drake_flexloop.experiments.scenario import load_scenario
from drake_flexloop.experiments.simulation import apply_overrides, run_scenario
from drake_flexloop.model.rig import Rig
from drake_flexloop.model.scalar_math import wrap_angle
from drake_flexloop.model.task_space import task_space_model
from drake_flexloop.plots import save
from drake_flexloop.plots.simulation_figures import tracking_comparison_figure


def theta_from_beta(beta):
    """Relative joint angles theta (6,) from the absolute angles of ``TaskSpaceModel.beta_from_rho``.

    ``beta`` is (2, 3): arm 1 (beta_1, beta_2, beta_3) and arm 2
    (beta_5, beta_4, beta_3), rad, the absolute angles of the bodies
    (docs/model.md section 2). Then theta_1 = beta_1, theta_2 = beta_2 - beta_1,
    theta_3 = beta_3 - beta_2, theta_4 = beta_4 - beta_3,
    theta_5 = beta_5 - beta_4, theta_6 = -beta_5. Any scalar type.
    """
    (b1, b2, b3), (b5, b4, _) = beta
    return np.array([b1, b2 - b1, b3 - b2, b4 - b3, b5 - b4, -b5])


@TemplateSystem.define("JointSpacePD_", T_list=[float, AutoDiffXd])
def JointSpacePD_(T):
    """The joint-space PD law of this example, for scalar type T (float, or AutoDiffXd to linearise)."""

    class Impl(LeafSystem_[T]):
        """``tau = K_p wrap(F_r^-1(rho_d) - theta) - K_d theta_dot``: six independent joint PD loops.

        Input ports: ``theta`` (6, rad) and ``theta_dot`` (6, rad/s), the
        measured joint angles and rates; ``rho_d`` (3: m, m, rad), the
        desired payload pose. Output port: ``tau`` (6, N m, joints 1..6),
        direct feedthrough of all three. No state.

        Parameters
        ----------
        rig : Rig
            The rig whose rigid inverse kinematics (its elbow branches, its
            undeformed link lengths) turns ``rho_d`` into ``theta_d``.
        kp : float or array_like (6,)
            Stiffness of each joint, N m/rad, > 0.
        kd : float or array_like (6,)
            Damping of each joint, N m s/rad, > 0.
        """

        def _construct(self, rig: Rig, *, kp, kd, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._rig = rig
            self._kp = _positive_gains("kp", kp)
            self._kd = _positive_gains("kd", kd)
            # Rigid IK for any scalar type: float solution, plus one Newton step for AutoDiffXd.
            self._ik = task_space_model(rig)
            self._theta = self.DeclareVectorInputPort("theta", 6)
            self._theta_dot = self.DeclareVectorInputPort("theta_dot", 6)
            self._rho_d = self.DeclareVectorInputPort("rho_d", 3)
            self.DeclareVectorOutputPort("tau", 6, self.CalcTau)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._rig, kp=other._kp, kd=other._kd, converter=converter)

        def theta_d_of(self, rho_d):
            """The rigid joint angles theta_d (6, rad) that put the payload at ``rho_d`` (3)."""
            return theta_from_beta(self._ik.beta_from_rho(rho_d))

        def CalcTau(self, context, output: BasicVector_[T]):
            theta = self._theta.Eval(context)
            error = wrap_angle(self.theta_d_of(self._rho_d.Eval(context)) - theta)  # rad, each in (-pi, pi]
            output.SetFromVector(self._kp * error - self._kd * self._theta_dot.Eval(context))

    return Impl


#: The float system: ``JointSpacePD(rig, kp=..., kd=...)``.
JointSpacePD = JointSpacePD_[None]

#: K_p (N m/rad) and K_d (N m s/rad) by sensor option (module docstring: why K_d is smaller when sampled).
DEFAULT_GAINS = {"ideal": (300.0, 8.0), "sampled": (300.0, 3.0)}


def _positive_gains(name, value):
    gains = np.broadcast_to(np.asarray(value, dtype=float), (6,)).copy()
    if not np.all(np.isfinite(gains)) or np.any(gains <= 0.0):
        raise ValueError(f"{name} = {value!r} is out of range; valid: finite numbers > 0 (one, or one per joint)")
    return gains


class _Parser(argparse.ArgumentParser):
    """Bad flags: one line on stderr and exit status 2."""

    def error(self, message):
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def _row(label, s):
    """One line of the comparison table from a run summary (errors in mm and mrad)."""
    return (f"{label:<38s} {1e3 * s['rms_error_m']:9.2f} {1e3 * s['max_error_m']:9.2f} "
            f"{1e3 * s['rms_error_phi_rad']:10.1f} {1e3 * s['max_error_phi_rad']:10.1f} "
            f"{1e3 * s['max_tip_deflection_m']:9.2f}")


def main(argv=None):
    parser = _Parser(description=__doc__.splitlines()[0])
    parser.add_argument("--kp", type=float, default=None, help="joint stiffness K_p, N m/rad (default 300)")
    parser.add_argument("--kd", type=float, default=None,
                        help="joint damping K_d, N m s/rad (default 8 with ideal sensors, 3 with sampled)")
    parser.add_argument("--sensors", choices=("ideal", "sampled"), default="ideal",
                        help="ideal (the plant's states) or sampled (1 ms encoders and gauges, noise, torque hold)")
    parser.add_argument("--duration", type=float, default=None, help="simulated time, s (default: the scenario's 4 s)")
    parser.add_argument("--out", type=Path, default=Path("build/examples"), help="output directory")
    parser.add_argument("--quick", action="store_true", default=os.environ.get("DRAKE_FLEXLOOP_QUICK") == "1",
                        help="simulate 0.5 s only")
    args = parser.parse_args(argv)
    for name, default in zip(("kp", "kd"), DEFAULT_GAINS[args.sensors]):
        value = getattr(args, name)
        if value is None:
            setattr(args, name, default)
        elif not (np.isfinite(value) and value > 0.0):
            parser.error(f"--{name} {value:g} is out of range; valid: > 0")
    if args.duration is not None and not (np.isfinite(args.duration) and args.duration > 0.0):
        parser.error(f"--duration {args.duration:g} is out of range; valid: > 0 s")
    duration = 0.5 if args.quick else args.duration

    # 1. The scenario L1: the paper's x-translation on the design plant.
    sc = apply_overrides(load_scenario("x_translation_c050"), plant="design", sensors=args.sensors,
                         duration=duration)

    # 2. The paper's eq. (54) (the default), then the joint-space PD in its place. The controller can be
    #    a System or, as here, a callable (scenario, rig) -> System: the rig is the one the scenario builds.
    #    A run the divergence guard stops is reported in one line (exit status 1), not as a traceback.
    runs = {"paper, eq. (54)": None,
            "joint-space PD": lambda scenario, rig: JointSpacePD(rig, kp=args.kp, kd=args.kd)}
    results = {}
    for label, controller in runs.items():
        try:
            results[label] = run_scenario(sc, controller=controller)
        except SimulationDiverged as err:
            gains = f" with K_p = {args.kp:g} N m/rad, K_d = {args.kd:g} N m s/rad" if controller else ""
            sys.stderr.write(f"{parser.prog}: the {label} run on {sc.sensors} sensors{gains} {err}\n")
            raise SystemExit(1) from None
    paper, own = results.values()

    # 3. The same summary for both runs.
    print(f"L1 ({sc.name}), {sc.plant} plant, {sc.sensors} sensors, {sc.duration:g} s; "
          f"joint PD K_p = {args.kp:g} N m/rad, K_d = {args.kd:g} N m s/rad")
    print(f"{'controller':<38s} {'x-y rms':>9s} {'x-y max':>9s} {'phi rms':>10s} {'phi max':>10s} {'max tip':>9s}")
    print(f"{'':<38s} {'(mm)':>9s} {'(mm)':>9s} {'(mrad)':>10s} {'(mrad)':>10s} {'(mm)':>9s}")
    labels = {"paper, eq. (54)": paper, "joint-space PD": own}
    for label, result in labels.items():
        print(_row(f"{label} [{result.summary['controller']}]", result.summary))

    # 4. One figure: payload x, y, phi of both runs against the desired path, and the tip deflections.
    path = save(tracking_comparison_figure(labels), args.out / "own_controller.png")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()

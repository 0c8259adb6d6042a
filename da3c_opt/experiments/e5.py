"""Experiment E5 (paper Sec. V-C): a heterogeneous team pushes an object in PyBullet.

Robots (defaults): A = KUKA iiwa 14 (torque control), B = Franka Panda (torque control),
C = mobile manipulator (position-based admittance control). Each end effector is tied to its
grasp point on the object by a spring-damper (5000 N/m, 500 N·s/m, :mod:`da3c_opt.bullet.coupling`)
so the force each robot exerts is measured. The object's mass and friction are unknown to the
controllers, which start from wrong estimates. Per robot and per 2 ms step (500 Hz):

1. capability: ``max_box`` of the robot's world-aligned (x, y) Jacobian with its torque limits and
   dynamics bias H q̈_d + C q̇ + G → per-axis F_kmax, capped at F_max = 10 N;
2. DA3C adaptive controller (:class:`~da3c_opt.control.adaptive.AdaptiveController`, δ = 1, 2, 3 N)
   with the deficiency bus → the force F_k + ΔF_k to apply (x, y);
3. motion: for the arms, the desired joint trajectory follows the grasp point with the (modified)
   reference velocity, redundancy resolved by null-space force-manipulability tracking
   (:func:`~da3c_opt.manipulability.tracking.nullspace_tracking_velocity`, target a sphere, like
   E3) → computed torque (``eqn:manipulator dynamics``) with the force as feed-forward; for the
   mobile manipulator, the force goes to the admittance controller → joint position/velocity
   commands.

The controllers see only the measured object velocity (vx, vy, ωz), the reference input F_t*
(from the desired circle and the *nominal* model), their own grasp point, state and limits and the
bus messages. ``run_e5(config)`` returns an :class:`E5Result` (logs, metrics); ``da3c sim e5``
and ``da3c demo`` (:mod:`da3c_opt.cli.sim_e5`) call :func:`run_with_outputs`.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray
from da3c_opt.errors import InvalidInputError, UnknownNameError
from da3c_opt.experiments.e5_config import (
    CONTROL_MODES,
    E5Config,
    RobotSpec,
    config_from_dict,
    default_robots,
    default_world,
    load_config,
)
from da3c_opt.experiments.e5_result import E5Result, RobotLog


def desired_velocity(t: float, radius: float, period: float) -> tuple[FloatArray, FloatArray]:
    """Desired (vx, vy, ωz) and its derivative on the circle (paper E3's form)."""
    w = 2.0 * np.pi / period
    v = np.array([-radius * w * np.sin(w * t), radius * w * np.cos(w * t), 0.0])
    a = np.array([-radius * w * w * np.cos(w * t), -radius * w * w * np.sin(w * t), 0.0])
    return v, a


def reference_inputs(
    ref: Any, t: FloatArray, radius: float, period: float
) -> tuple[FloatArray, FloatArray]:
    """Desired velocities (T, 3) and reference inputs F_t* (T, 3) on the circle for all times t
    (T,) at once: F_t* = B*⁻¹ (ẍ_des − A* ẋ_des) + N_cg, N_cg = 0 for the planar object
    (``eqn:reference_model`` solved for F_t*; the same as ``ReferenceModel.reference_input``
    sample by sample, vectorized because it is public, time-only knowledge)."""
    w = 2.0 * np.pi / period
    z = np.zeros_like(t)
    V = np.column_stack([-radius * w * np.sin(w * t), radius * w * np.cos(w * t), z])
    A = np.column_stack([-radius * w * w * np.cos(w * t), -radius * w * w * np.sin(w * t), z])
    M = np.linalg.inv(ref.B_star)
    F = (A - V @ ref.A_star.T) @ M.T
    return V, F


def nominal_reference(cfg: E5Config) -> Any:
    """The reference model (``eqn:reference_model``) of the controllers' nominal object of
    ``cfg`` (planar): what every robot knows before it adapts."""
    from da3c_opt.control.object_model import ObjectParams
    from da3c_opt.control.reference import ReferenceModel

    return ReferenceModel.from_params(
        ObjectParams(
            mass=cfg.nominal_mass,
            inertia=cfg.nominal_inertia,
            mu_l=cfg.nominal_mu_l,
            mu_r=cfg.nominal_mu_r,
        ),
        planar=True,
    )


# ---------------------------------------------------------------------------------- runner
def _robots_step(
    members: list[Any],
    i: int,
    t: float,
    obj: Any,
    xdot_o: FloatArray,
    F_ref: FloatArray,
    shutdown: tuple[str | None, float],
    notes: list[str],
    motion: Any = None,
) -> tuple[list[FloatArray], int]:
    """Step i at t [s] of every robot (the shutdown applied first): both phases of the
    controllers, the motion laws robot by robot or, given ``motion`` (a
    :class:`~da3c_opt.bullet.compiled_step.CompiledMotion`), in one compiled call. Returns the
    active robots' reference copies and the torque-limit excesses."""
    off_label, off_time = shutdown
    for m in members:
        if m.active and t >= off_time and m.spec.label == off_label:
            m.switch_off()
            notes.append(f"t={t:.3f} s: robot {off_label} switched off")
        if not m.active:
            m.hold()
    active = [m for m in members if m.active]
    if motion is not None:
        motion.step(active, i, t, obj, xdot_o, F_ref)
        ratios = [motion.ratios[id(m)] for m in active]
    else:
        ratios = [m.step(i, t, obj, xdot_o, F_ref) for m in active]
    refs = []
    violations = 0
    for m, ratio in zip(active, ratios, strict=True):
        refs.append(m._out.xdot_ref)
        if ratio > 1.0 and m.ct is not None:
            violations += 1
            if len(notes) < 50:
                notes.append(
                    f"t={t:.3f} s: robot {m.spec.label} torque at "
                    f"{ratio:.3f} x tau_max (not clipped)"
                )
    if motion is None or motion.controllers is None:
        for m in active:
            m.finish(t)
    return refs, violations


def _engine(cfg: E5Config, members: list[Any], bus: Any, engine: str, validated: bool) -> Any:
    """The :class:`~da3c_opt.bullet.compiled_step.CompiledMotion` of ``engine``: "motion" (the
    motion laws compiled), "generated" (the controllers too), "auto" ("generated" on the fast
    path with a C compiler); None for "python" (and "auto" on the validated path or without a
    compiler). The controllers stay in Python where the generated step does not cover the
    configuration (:func:`~da3c_opt.bullet.compiled_control.reason`)."""
    from da3c_opt.bullet.compiled_control import CompiledControllers, reason
    from da3c_opt.bullet.compiled_step import ENGINES, CompiledMotion
    from da3c_opt.symbolic.codegen import find_compiler

    if engine not in ENGINES:
        raise UnknownNameError("engine", str(engine), ENGINES)
    if engine != "auto" and engine != "python" and validated:
        raise InvalidInputError("engine", "'python' or 'auto' with validated=True", engine)
    if engine == "python" or validated or (engine == "auto" and find_compiler() is None):
        return None
    controllers = None
    if engine != "motion" and reason(cfg) is None:
        controllers = CompiledControllers(members, bus, cfg.world.dt)
    return CompiledMotion(members, controllers)


def _mean_reference(refs: list[FloatArray]) -> tuple[float, float, float]:
    """The mean of the active robots' reference copies, in floats (= sum(refs) / len)."""
    sx = sy = sw = 0.0
    for r in refs:
        rx, ry, rw = r.tolist()
        sx += rx
        sy += ry
        sw += rw
    nr = len(refs)
    return (sx / nr, sy / nr, sw / nr)


def run_e5(
    config: E5Config | None = None,
    progress: bool = False,
    frame_callback: Callable[[Any, int], None] | None = None,
    validated: bool = False,
    engine: str = "auto",
) -> E5Result:
    """Run experiment E5 and return its logs and metrics.

    Args:
        config: the scenario (default: the built-in :class:`E5Config`).
        progress: show a progress bar on stderr.
        frame_callback: called as ``frame_callback(world, step)`` after every step (used to
            render an animation).
        validated: run every step through the validated public functions (observations,
            ``max_box``, the tracking law, the robot controllers' and the PyBullet robot's
            public methods, the coupling's ``apply``, ``object_state``) instead of their
            kernels: the reference the fast path is tested against (the same logs within
            1e-9, ``tests/test_e5_fast.py``), slower.
        engine: ``"generated"``: the DA3C controllers with their deficiency exchange
            (:mod:`da3c_opt.bullet.compiled_control`, the generated team engine's step) and
            the motion laws (IK, computed torque, admittance:
            :mod:`da3c_opt.bullet.compiled_step`) each in one generated-C call per step for
            the team (the controllers in Python on a delayed bus); ``"motion"``: only the
            motion laws compiled; ``"python"``: robot by robot in Python; ``"auto"``
            (default): ``"generated"`` on the fast path when a C compiler is found, else
            Python. The same logs within 1e-9 (``tests/test_e5_fast.py``).

    Raises:
        InvalidInputError / UnknownNameError: bad configuration (names the field);
        PyBulletMissingError: PyBullet is not installed (says how to install it).
    """
    from da3c_opt.bullet.compiled_control import reason
    from da3c_opt.bullet.stack import RobotStack
    from da3c_opt.bullet.world import PyBulletWorld
    from da3c_opt.control.bus import CommunicationBus

    cfg = E5Config() if config is None else config
    if not isinstance(cfg, E5Config):
        raise InvalidInputError("config", "an E5Config", cfg)
    dt = cfg.world.dt
    steps = int(round(cfg.duration / dt))
    labels = [s.label for s in cfg.robots]
    bus = CommunicationBus(cfg.bus_drop, cfg.bus_delay, cfg.seed, receivers=labels, dt=dt)
    ref = nominal_reference(cfg)
    K = len(cfg.robots)
    T = steps
    pos = np.zeros((T, 3))
    vel = np.zeros((T, 3))
    vdes = np.zeros((T, 3))
    vref = np.zeros((T, 3))
    notes: list[str] = []
    violations = 0
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=T, desc="E5 PyBullet", unit="step", file=sys.stderr, mininterval=0.5)
    V_des, F_refs = reference_inputs(ref, np.arange(T) * dt, cfg.circle_radius, cfg.circle_period)
    vdes[:] = V_des
    logs: dict[str, dict[str, FloatArray]] = {}
    with PyBulletWorld(cfg.world) as world:
        members = [RobotStack(s, cfg, world, bus, K, validated) for s in cfg.robots]
        world.robots = [m.pb for m in members]
        stepper = _engine(cfg, members, bus, engine, validated)
        if stepper is not None and stepper.controllers is None and engine == "generated":
            notes.append(f"controllers in Python: {reason(cfg)}")
        for m in members:
            logs[m.spec.label] = m.attach_log(T)
        off_label, off_time = cfg.shutdown if cfg.shutdown is not None else (None, np.inf)
        t0 = time.perf_counter()
        c0 = time.process_time()
        for i in range(T):
            t = i * dt
            obj: Any = world.object_state() if validated else world.object_floats()
            v, w = obj.velocity, obj.omega
            xdot_o = np.array((v[0], v[1], w[2]))
            pos[i] = (obj.position[0], obj.position[1], obj.yaw)
            vel[i] = xdot_o
            refs, n_viol = _robots_step(
                members, i, t, obj, xdot_o, F_refs[i], (off_label, off_time), notes, stepper
            )
            violations += n_viol
            vref[i] = _mean_reference(refs) if refs else V_des[i]
            if stepper is not None:
                stepper.couple(i, obj)  # every robot's coupling in one pass
            else:
                for m in members:
                    m.couple(i, obj)
            if validated:
                world.apply_viscous_friction(obj)
            else:
                world._apply_viscous(obj.position, obj.velocity, obj.omega)
            world.step()
            if frame_callback is not None:
                frame_callback(world, i)
            if bar is not None:
                bar.update(1)
        if stepper is not None:
            stepper.flush_logs()
        wall = time.perf_counter() - t0
        cpu = time.process_time() - c0
    if bar is not None:
        bar.close()
    return _result(cfg, pos, vel, vdes, vref, logs, bus, (wall, cpu), violations, notes)


def _result(
    cfg: E5Config,
    pos: FloatArray,
    vel: FloatArray,
    vdes: FloatArray,
    vref: FloatArray,
    logs: dict[str, dict[str, FloatArray]],
    bus: Any,
    times: tuple[float, float],
    violations: int,
    notes: list[str],
) -> E5Result:
    """The :class:`E5Result` of a run: logs, integrated desired and reference positions."""
    wall, cpu = times
    dt = cfg.world.dt
    tt = np.arange(pos.shape[0]) * dt
    p0 = pos[0, :2]
    pos_des = p0 + np.vstack([np.zeros(2), np.cumsum(vdes[:-1, :2] * dt, axis=0)])
    pos_ref = p0 + np.vstack([np.zeros(2), np.cumsum(vref[:-1, :2] * dt, axis=0)])
    robots = tuple(
        RobotLog(
            label=s.label,
            robot=s.robot,
            control=s.control,
            delta=float(s.delta),
            f_max=float(s.f_max),
            **logs[s.label],
        )
        for s in cfg.robots
    )
    return E5Result(
        config=cfg,
        t=tt,
        position=pos,
        velocity=vel,
        xdot_des=vdes,
        xdot_ref=vref,
        pos_des=pos_des,
        pos_ref=pos_ref,
        robots=robots,
        messages=int(bus.messages),
        bytes=int(bus.bytes),
        wall_time=float(wall),
        real_time_factor=float(cfg.duration / max(wall, 1e-9)),
        cpu_time=float(cpu),
        torque_violations=violations,
        notes=tuple(notes),
    )


# ---------------------------------------------------------------------------------- outputs
def write_outputs(
    result: E5Result, out_dir: str | Path, frames: list[Any] | None = None
) -> dict[str, str]:
    """Figure (``e5.png``), logs (``e5.npz``, ``e5.csv``), summary (``e5_summary.json``) and,
    when frames are given, ``e5.gif`` in ``out_dir``. Returns {kind: path}."""
    from da3c_opt.plots.e5 import plot_e5, save_gif

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "figure": str(plot_e5(result, out / "e5.png")),
        "npz": str(result.save_npz(out / "e5.npz")),
        "csv": str(result.save_csv(out / "e5.csv")),
    }
    summ = out / "e5_summary.json"
    summ.write_text(json.dumps(result.summary(), indent=2))
    paths["summary"] = str(summ)
    if frames:
        paths["gif"] = str(save_gif(frames, out / "e5.gif"))
    return paths


def run_with_outputs(
    config: E5Config,
    out_dir: str | Path,
    progress: bool = True,
    gif: bool = False,
    gif_fps: float = 10.0,
    engine: str = "auto",
) -> tuple[E5Result, dict[str, str]]:
    """Run E5 (``engine``: :func:`run_e5`'s), render a GIF when asked (one frame per 1/gif_fps
    s of simulated time, headless TinyRenderer; slows the run), and write every output to
    ``out_dir``."""
    frames: list[Any] = []
    callback = None
    if gif:
        every = max(1, int(round(1.0 / (gif_fps * config.world.dt))))
        robots: list[Any] = []

        def callback(world: Any, i: int) -> None:
            if i % every:
                return
            if not robots:  # the robots of this world, drawn with proxies where needed
                robots.extend(world.robots)
                for r in robots:
                    if not r.has_visuals():
                        r.add_proxy_visuals()
            for r in robots:
                r.update_proxy_visuals()
            frames.append(world.render(320, 240))

    result = run_e5(config, progress=progress, frame_callback=callback, engine=engine)
    return result, write_outputs(result, out_dir, frames or None)


def __getattr__(name: str) -> Any:
    """``RobotStack`` and ``solve_position_ik`` (:mod:`da3c_opt.bullet.stack`), imported on
    first use so that ``da3c --help`` does not load pinocchio."""
    if name in ("RobotStack", "solve_position_ik"):
        from da3c_opt.bullet import stack as e5_stack

        return getattr(e5_stack, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "CONTROL_MODES",
    "E5Config",
    "E5Result",
    "RobotLog",
    "RobotSpec",
    "config_from_dict",
    "default_robots",
    "default_world",
    "desired_velocity",
    "load_config",
    "nominal_reference",
    "reference_inputs",
    "run_e5",
    "run_with_outputs",
    "write_outputs",
]

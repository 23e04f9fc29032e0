"""The driver contract kit: the checks every `HandDriver` must pass, as data.

`CHECKS` is a tuple of named checks; each says when it applies (`Check.applies`, from the
driver's declared `Capabilities`) and what it does (`Check.run`). `iter_checks` runs them
against one driver, yielding a `CheckResult` each as it ends (`run_checks`: all at once);
``adroit driver check DRIVER`` prints them, and the tests run the same checks against every
builtin driver. They check what the node relies on, not physics (each driver's own tests).

The checks write valve commands: zeros (hold) and a few out-of-range values (clipped to a
full vent or full supply for one command). One instance is configured once, so a driver
that holds a port or a device can be checked. Each check runs on a `DriverRunner` under a time
limit (`CHECK_TIMEOUT_S`); one that hangs fails and the rest are skipped. No ROS here.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field

import numpy as np
from adroit_msgs_py.layout import N_CYLINDERS
from adroit_msgs_py.timing import STEPS_PER_PERIOD

from adroit_sim_node import scenes
from adroit_sim_node.driver import (
    GROUP_FIELDS,
    SENSOR_GROUPS,
    SENSOR_OBJECT_POSE,
    STAMPS_SYSTEM,
    Capabilities,
    ConfigurationError,
    DriverConfig,
    HandDriver,
    HandReading,
    LifecycleError,
    UnsupportedOperation,
    check_reading,
    resolve_driver,
)
from adroit_sim_node.driver_runner import DriverRunner, DriverTimeout
from adroit_sim_node.settings import SimSettings

PASS, FAIL, SKIP = "PASS", "FAIL", "SKIP"
READ_DEADLINE_S: float = SimSettings.driver_timeout_s
"""The sim node's default deadline of a driver call (``driver_timeout_s``), s."""
RESET_TOLERANCE_RAD = 0.05
"""Largest joint error after a reset, rad."""
REALTIME_GAP_S = 0.02
"""Time between two reads of a realtime driver whose stamps must differ, s."""
SYSTEM_CLOCK_TOLERANCE_S = 1.0
"""Largest difference between a system-time stamp and the system clock at the read, s."""
CHECK_TIMEOUT_S = 30.0
"""Longest one check (or the driver's configure) may take, s."""
DEFAULT_READS = 200
"""Reads timed by ``read_timing``."""
CONTRACT_READS = 5
"""Reads tested by ``reading_contract``."""


class CheckFailed(Exception):
    """A check found the driver breaking the contract; the message says how."""


@dataclass(frozen=True)
class CheckResult:
    """The outcome of one check: `PASS`, `FAIL` (detail: the reason) or `SKIP` (detail: why)."""

    name: str
    outcome: str
    detail: str = ""

    def line(self) -> str:
        """``PASS name``, ``FAIL name: reason`` or ``SKIP name: why``."""
        return f"{self.outcome} {self.name}" + (f": {self.detail}" if self.detail else "")


@dataclass
class CheckContext:
    """What a check runs against: the driver class and its one instance, its declaration (None
    until ``declaration`` passed), its configuration, the reads ``read_timing`` times, and
    what was wrong with its answers before its configure (``life_cycle`` judges them)."""

    cls: type[HandDriver]
    config: DriverConfig
    reads: int = DEFAULT_READS
    caps: Capabilities | None = None
    unconfigured: list[str] = field(default_factory=list)
    instance: HandDriver | None = None

    @property
    def driver(self) -> HandDriver:
        """The configured driver, activated if a check left it inactive."""
        if not self.instance.active:
            self.instance.activate()
        return self.instance


@dataclass(frozen=True)
class Check:
    """One named check: what it proves (`summary`), `run` (returns a detail to print, or "";
    raises `CheckFailed`, or any error, if the driver fails it), whether the driver's
    declaration makes it applicable (`applies`) and, if not, why it is skipped (`skip_reason`)."""

    name: str
    summary: str
    run: Callable[[CheckContext], str]
    applies: Callable[[Capabilities], bool] = lambda caps: True
    skip_reason: str = ""


def _expect(condition: bool, message: str) -> None:
    if not condition:
        raise CheckFailed(message)


def _expect_raises(error: type[BaseException], call: Callable[[], object], what: str) -> str:
    """Call `call`; fail unless it raises `error`."""
    try:
        call()
    except error:
        return ""
    except Exception as exc:  # any other error is the finding
        raise CheckFailed(f"{what} raised {type(exc).__name__} ({exc}), expected {error.__name__}") from exc
    raise CheckFailed(f"{what} did not raise {error.__name__}")


def _read(driver: HandDriver) -> HandReading:
    reading = driver.read()
    _expect(isinstance(reading, HandReading), f"read() returned {type(reading).__name__}, not a HandReading")
    return reading


def _pass_time(ctx: CheckContext, steps: int) -> None:
    """Let time pass: `steps` physics steps of a stepping driver, `REALTIME_GAP_S` of a realtime one."""
    if ctx.caps.can_step:
        ctx.driver.step(steps)
    else:
        time.sleep(REALTIME_GAP_S)


# -- the checks --------------------------------------------------------------------
def _declaration(ctx: CheckContext) -> str:
    cls = ctx.cls
    _expect(isinstance(cls.name, str) and bool(cls.name), f"name: expected a non-empty string, got {cls.name!r}")
    for attr in ("supports_reset", "supports_step"):
        _expect(isinstance(getattr(cls, attr), bool), f"{attr}: expected a bool, got {getattr(cls, attr)!r}")
    caps = cls.capabilities()  # ConfigurationError names unknown groups or stamps
    _expect(Capabilities.from_json(caps.to_json()) == caps, "capabilities do not survive to_json/from_json")
    if caps.can_step:
        dt = cls.physics_dt_s
        _expect(isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0,
                f"physics_dt_s: a stepping driver needs a positive step, got {dt!r}")
    ops = [op for op, can in (("reset", caps.can_reset), ("step", caps.can_step)) if can]
    return (f"{caps.driver}: {', '.join(ops) or 'no reset, no step'}; measures "
            f"{', '.join(sorted(caps.measures)) or 'no optional group'}; {caps.stamps} stamps")


def _probe_unconfigured(driver: HandDriver) -> list[str]:
    """What is wrong with `driver`'s answers before its configure (read and write must refuse)."""
    outcomes = [_outcome("", lambda call=call, what=what: _expect_raises(LifecycleError, call, what))[0]
                for what, call in (("read before configure", driver.read),
                                   ("write before configure", lambda: driver.write(np.zeros(N_CYLINDERS))))]
    return [r.detail for r in outcomes if r.outcome == FAIL]


def _life_cycle(ctx: CheckContext) -> str:
    _expect(not ctx.unconfigured, "; ".join(ctx.unconfigured))
    driver = ctx.instance
    if driver.active:
        driver.deactivate()
    _expect_raises(LifecycleError, driver.read, "read before activate")
    _expect_raises(LifecycleError, lambda: driver.write(np.zeros(N_CYLINDERS)), "write before activate")
    for attempt in ("activate", "activate again after deactivate"):
        driver.activate()
        _expect(driver.active, f"{attempt}: the driver is not active")
        _read(driver)
        driver.write(np.zeros(N_CYLINDERS))
        driver.deactivate()
        _expect(not driver.active, "deactivate: the driver is still active")
        _expect_raises(LifecycleError, driver.read, "read after deactivate")
        _expect_raises(LifecycleError, lambda: driver.write(np.zeros(N_CYLINDERS)), "write after deactivate")
    driver.activate()
    return "read/write refused before configure, before activate and after deactivate; activates twice"


def _reading_contract(ctx: CheckContext) -> str:
    driver = ctx.driver
    driver.write(np.zeros(N_CYLINDERS))
    kept: list[tuple[HandReading, np.ndarray]] = []
    for i in range(CONTRACT_READS):
        if i:
            _pass_time(ctx, STEPS_PER_PERIOD)
        reading = _read(driver)
        try:
            check_reading(reading, ctx.caps, ctx.config.scene.has_object)
        except ValueError as exc:
            raise CheckFailed(f"read {i + 1}: {exc}") from exc
        if reading.obj_quat_wxyz is not None:
            norm = float(np.linalg.norm(reading.obj_quat_wxyz))
            _expect(abs(norm - 1.0) < 1e-3, f"read {i + 1}: obj_quat_wxyz has norm {norm:.4f}, not 1")
        kept.append((reading, np.array(reading.q, copy=True)))
    for i, (reading, q) in enumerate(kept):
        _expect(np.array_equal(np.asarray(reading.q), q),
                f"read {i + 1}: its q changed after later reads (return copies, not the driver's buffers)")
    return f"{CONTRACT_READS} reads in scene {ctx.config.scene.name!r}"


def _undeclared_groups(ctx: CheckContext) -> str:
    reading = _read(ctx.driver)
    checked = []
    for group in SENSOR_GROUPS:
        if group in ctx.caps.measures and (group != SENSOR_OBJECT_POSE or ctx.config.scene.has_object):
            continue
        for name in GROUP_FIELDS[group]:
            why = "not declared" if group not in ctx.caps.measures else "the scene has no object"
            _expect(getattr(reading, name) is None, f"{name}: expected None ({group} {why}), got a value")
            checked.append(name)
    return f"None: {', '.join(checked)}" if checked else "every group is declared and present"


def _stamps_advance(ctx: CheckContext) -> str:
    driver = ctx.driver
    stamps = []
    for i in range(3):
        if i:
            _pass_time(ctx, 1)
        before = time.time_ns()
        stamp = _read(driver).stamp_ns
        after = time.time_ns()
        if ctx.caps.stamps == STAMPS_SYSTEM:
            tolerance = SYSTEM_CLOCK_TOLERANCE_S * 1e9
            _expect(before - tolerance <= stamp <= after + tolerance,
                    f"stamp {stamp} is {(stamp - after) / 1e9:+.3f} s from the system clock; system stamps "
                    f"are ns since the epoch")
        stamps.append(int(stamp))
    gaps = np.diff(stamps)
    how = "after step(1)" if ctx.caps.can_step else f"between reads {REALTIME_GAP_S * 1e3:.0f} ms apart"
    _expect(bool(np.all(gaps > 0)), f"stamps {stamps} do not advance {how} (stale readings)")
    return f"advance {how} (by {', '.join(f'{g / 1e6:.3f}' for g in gaps)} ms)"


def _read_timing(ctx: CheckContext) -> str:
    driver = ctx.driver
    times = []
    slow_allowed = ctx.reads // 100
    for _ in range(ctx.reads):
        if ctx.caps.can_step:
            driver.step(STEPS_PER_PERIOD)
        start = time.perf_counter()
        _read(driver)
        times.append(time.perf_counter() - start)
        if sum(t >= READ_DEADLINE_S for t in times) > slow_allowed:
            raise CheckFailed(f"{sum(t >= READ_DEADLINE_S for t in times)} of the first {len(times)} reads over "
                              f"the node's deadline {READ_DEADLINE_S} s (slowest {max(times) * 1e3:.1f} ms)")
    p50, p99 = np.percentile(times, [50, 99])
    text = f"p50 {p50 * 1e3:.3f} ms, p99 {p99 * 1e3:.3f} ms over {ctx.reads} reads"
    _expect(p99 < READ_DEADLINE_S, f"{text}: p99 over the node's deadline {READ_DEADLINE_S} s")
    return text


def _bad_commands(ctx: CheckContext) -> str:
    driver = ctx.driver
    written: list[np.ndarray] = []
    hook = driver.on_write

    def on_write(u: np.ndarray) -> None:
        written.append(np.array(u, copy=True))
        hook(u)

    driver.on_write = on_write  # an instance attribute: the base class's write calls it
    try:
        nan_one = np.zeros(N_CYLINDERS)
        nan_one[17] = np.nan
        inf_one = np.zeros(N_CYLINDERS)
        inf_one[3] = -np.inf
        for what, u in ((f"{N_CYLINDERS - 1} commands", np.zeros(N_CYLINDERS - 1)),
                        (f"{N_CYLINDERS + 1} commands", np.zeros(N_CYLINDERS + 1)),
                        ("a NaN command", nan_one), ("an infinite command", inf_one)):
            _expect_raises(ValueError, lambda u=u: driver.write(u), f"write of {what}")
            _expect(not written, f"write of {what}: raised, but the command reached on_write")
        u = np.zeros(N_CYLINDERS)
        u[:3] = [-1.5, -7.0, 1.5]
        clipped = driver.write(u)
        _expect(clipped == 3, f"write of 3 out-of-range values: reported {clipped!r} clipped, expected 3")
        _expect(len(written) == 1 and np.array_equal(written[0], np.clip(u, -1.0, 1.0)),
                "write of out-of-range values: on_write did not get the clipped command")
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            huge = driver.write(np.full(N_CYLINDERS, 1.7e308))
        _expect(huge == N_CYLINDERS, f"write of 40 values of 1.7e308: reported {huge!r} clipped, expected 40")
    finally:
        del driver.on_write
        driver.write(np.zeros(N_CYLINDERS))
    return "wrong length and non-finite refused, nothing written; out of range clipped and counted"


def _unsupported_operations(ctx: CheckContext) -> str:
    driver = ctx.driver
    refused = []
    if not ctx.caps.can_reset:
        _expect_raises(UnsupportedOperation, lambda: driver.reset(scenes.InitialState()), "reset")
        refused.append("reset")
    if not ctx.caps.can_step:
        _expect_raises(UnsupportedOperation, lambda: driver.step(1), "step(1)")
        refused.append("step")
    return f"{' and '.join(refused)} raise UnsupportedOperation"


_RESET_STATES = (scenes.InitialState(), scenes.InitialState(hand_pose="mid"),
                 scenes.InitialState(hand_pose="cradle", noise_fraction=0.05, seed=3, draw=1))


def _reset(ctx: CheckContext) -> str:
    driver = ctx.driver
    scene = ctx.config.scene
    worst = 0.0
    for initial in _RESET_STATES:
        before = _read(driver).stamp_ns
        driver.reset(initial)
        reading = _read(driver)
        label = f"reset to pose {initial.pose_name(scene)!r} (noise {initial.noise_fraction})"
        _expect(reading.stamp_ns > before, f"{label}: the stamp did not advance ({before} -> {reading.stamp_ns})")
        error = np.abs(np.asarray(reading.q) - scenes.initial_joints(initial, scene, initial.rng()))
        worst = max(worst, float(error.max()))
        _expect(error.max() <= RESET_TOLERANCE_RAD,
                f"{label}: joint error {error.max():.3f} rad (limit {RESET_TOLERANCE_RAD})")
    return f"{len(_RESET_STATES)} resets, largest joint error {worst:.4f} rad"


def _step(ctx: CheckContext) -> str:
    driver = ctx.driver
    dt_ns = ctx.cls.physics_dt_s * 1e9
    for n in (1, STEPS_PER_PERIOD):
        before = _read(driver).stamp_ns
        driver.step(n)
        gained = _read(driver).stamp_ns - before
        _expect(abs(gained - n * dt_ns) <= n, f"step({n}): the stamp advanced {gained} ns, expected "
                                              f"{n} * physics_dt_s = {n * dt_ns:.0f} ns")
    for n in (0, -1):
        _expect_raises(ValueError, lambda n=n: driver.step(n), f"step({n})")
    return f"stamps advance n * {ctx.cls.physics_dt_s * 1e3:g} ms; step(0) refused"


def _deactivate_idempotent(ctx: CheckContext) -> str:
    driver = ctx.driver
    driver.deactivate()
    driver.deactivate()
    _expect(not driver.active, "the driver is active after deactivate")
    _expect_raises(LifecycleError, driver.read, "read after two deactivates")
    return "a second deactivate does nothing"


CHECKS: tuple[Check, ...] = (
    Check("declaration", "capabilities() is valid (name, groups, stamps, physics_dt_s)", _declaration),
    Check("life_cycle", "read and write refused outside the active state; activates twice", _life_cycle),
    Check("reading_contract", "readings pass check_reading and do not change later", _reading_contract),
    Check("undeclared_groups", "fields of unmeasured groups (or of no object) are None", _undeclared_groups),
    Check("stamps_advance", "stamps advance (realtime: reads 20 ms apart; stepping: after step)", _stamps_advance),
    Check("read_timing", "p99 of the read times under the node's default deadline", _read_timing),
    Check("bad_commands", "wrong length, non-finite refused, nothing written; out of range clipped, counted",
          _bad_commands),
    Check("unsupported_operations", "reset and step raise UnsupportedOperation where not declared",
          _unsupported_operations, lambda caps: not (caps.can_reset and caps.can_step),
          "the driver declares both reset and step"),
    Check("reset", "reset restores scenes.initial_joints within 0.05 rad, the stamp advancing", _reset,
          lambda caps: caps.can_reset, "the driver does not declare reset"),
    Check("step", "step(n) advances the stamp n * physics_dt_s; step(0) raises ValueError", _step,
          lambda caps: caps.can_step, "the driver does not declare step"),
    Check("deactivate_idempotent", "a second deactivate does nothing", _deactivate_idempotent),
)
"""Every check, in the order they run (``declaration`` first, ``deactivate_idempotent`` last)."""
CHECK_NAMES: tuple[str, ...] = tuple(c.name for c in CHECKS)


def run_checks(driver: str | type[HandDriver], **options) -> list[CheckResult]:
    """The results of `iter_checks` (same arguments), all at once."""
    return list(iter_checks(driver, **options))


def iter_checks(driver: str | type[HandDriver], scene: str = scenes.POSITIONING,
                reads: int = DEFAULT_READS, only: Iterable[str] | None = None,
                config: DriverConfig | None = None, timeout_s: float = CHECK_TIMEOUT_S) -> Iterator[CheckResult]:
    """Run the checks against one instance of `driver`, yielding a result per check as it ends.

    Args:
        driver: a driver name (`resolve_driver`) or class.
        scene: the scene it is configured with (`scenes.SCENES`), unless `config` is given.
        reads: reads timed by ``read_timing`` (at least 1).
        only: the names of the checks to run (``declaration`` always runs); default all.
        config: the configuration (default: `scene`'s, with the default pneumatics and noise).
        timeout_s: time limit of each check and of the configure.

    Raises:
        ValueError: an unknown driver, check name or scene, or `reads` < 1.
        ConfigurationError: the driver cannot be built or configured.
    """
    cls = resolve_driver(driver) if isinstance(driver, str) else driver
    wanted = set(CHECK_NAMES if only is None else only) | {"declaration"}
    unknown = sorted(wanted - set(CHECK_NAMES))
    if unknown:
        raise ValueError(f"driver check: unknown checks {unknown}; expected some of {list(CHECK_NAMES)}")
    if reads < 1:
        raise ValueError(f"--reads: expected at least 1, got {reads}")
    ctx = CheckContext(cls, config or DriverConfig(scene=scenes.scene_config(scene)), reads=reads)
    declared = _outcome(CHECKS[0].name, lambda: _declaration(ctx))[0]
    yield declared
    rest = [c for c in CHECKS[1:] if c.name in wanted]
    if declared.outcome != PASS:
        yield from (CheckResult(c.name, SKIP, "no valid declaration") for c in rest)
        return
    ctx.caps = cls.capabilities()
    worker = DriverRunner(f"check-{cls.name}")
    hung = False
    try:
        ctx.instance = _open(cls, ctx, worker, timeout_s)
        for check in rest:
            if hung:
                yield CheckResult(check.name, SKIP, "an earlier check hung")
            elif not check.applies(ctx.caps):
                yield CheckResult(check.name, SKIP, check.skip_reason)
            else:
                result, hung = _outcome(check.name, lambda c=check: worker.call(c.run, ctx, timeout=timeout_s,
                                                                                what=c.name))
                yield result
    finally:
        if not hung and ctx.instance is not None:
            _outcome("", lambda: worker.call(ctx.instance.deactivate, timeout=timeout_s))  # leave it vented
        worker.close()


def _open(cls: type[HandDriver], ctx: CheckContext, worker: DriverRunner, timeout_s: float) -> HandDriver:
    """A new instance of `cls`, probed before its configure (`CheckContext.unconfigured`), then configured."""
    def build() -> HandDriver:
        instance = cls()
        ctx.unconfigured = _probe_unconfigured(instance)
        instance.configure(ctx.config)
        return instance

    try:
        return worker.call(build, timeout=timeout_s, what="configure")
    except Exception as exc:  # whatever stops it, it cannot be configured
        raise ConfigurationError(f"driver {cls.name!r} cannot be configured for scene "
                                 f"{ctx.config.scene.name!r}: {type(exc).__name__}: {exc}") from exc


def _outcome(name: str, call: Callable[[], str]) -> tuple[CheckResult, bool]:
    """The result of the check `name` done by `call`, and whether it hung."""
    try:
        return CheckResult(name, PASS, call() or ""), False
    except DriverTimeout as exc:
        return CheckResult(name, FAIL, f"hung: {exc}"), True
    except CheckFailed as exc:
        return CheckResult(name, FAIL, str(exc)), False
    except Exception as exc:  # noqa: BLE001 - any error of the driver is a failure of the check
        return CheckResult(name, FAIL, f"{type(exc).__name__}: {exc}"), False

"""The driver contract kit (`driver_check`) and ``adroit driver check``: each check finds its fault,
a hardware-like driver passes the realtime branches, and the command's lines and exit status."""

import itertools
import os
import subprocess
import sys
from pathlib import Path

import pytest
from adroit_sim_node.driver import STAMPS_SYSTEM, Capabilities, ConfigurationError
from adroit_sim_node.driver_check import (
    CHECK_NAMES,
    CHECKS,
    FAIL,
    PASS,
    SKIP,
    run_checks,
)

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))  # the broken drivers, importable as the command imports them

import broken_driver as broken

ADROIT = Path(sys.prefix) / "bin" / "adroit"
READS = 20


def adroit_driver_check(*args: str) -> subprocess.CompletedProcess:
    # tests/sim before the test's own PYTHONPATH: the CLI runs the code under test
    path = os.pathsep.join(filter(None, (str(HERE), os.environ.get("PYTHONPATH"))))
    return subprocess.run([str(ADROIT), "driver", "check", *args, "--reads", str(READS)], capture_output=True,
                          text=True, timeout=120, check=False, env={**os.environ, "PYTHONPATH": path})


def test_the_checks_are_named_once_and_say_what_they_prove():
    assert len(set(CHECK_NAMES)) == len(CHECKS)
    assert CHECK_NAMES[0] == "declaration" and CHECK_NAMES[-1] == "deactivate_idempotent"
    declarations = [Capabilities("any", reset, step, frozenset(), STAMPS_SYSTEM)
                    for reset, step in itertools.product((False, True), repeat=2)]
    for check in CHECKS:
        assert check.summary, check.name
        if not all(check.applies(caps) for caps in declarations):
            assert check.skip_reason, f"{check.name}: can be skipped, but says not why"


def test_every_check_has_a_broken_driver():
    assert {check for check, _ in broken.BROKEN} == set(CHECK_NAMES)


@pytest.mark.parametrize("check, driver", broken.BROKEN, ids=[f"{c}-{d.name}" for c, d in broken.BROKEN])
def test_each_check_finds_its_fault(check, driver):
    results = {r.name: r for r in run_checks(driver, only=[check], reads=5)}
    assert results[check].outcome == FAIL, results[check].line()
    if check != "declaration":
        assert results["declaration"].outcome == PASS


def test_a_hardware_like_driver_passes_the_realtime_checks():
    results = {r.name: r for r in run_checks(broken.WallClockMock, reads=READS)}
    assert {n for n, r in results.items() if r.outcome == SKIP} == {"reset", "step"}, results
    assert all(r.outcome == PASS for n, r in results.items() if n not in ("reset", "step")), \
        [r.line() for r in results.values()]
    assert "20 ms apart" in results["stamps_advance"].detail
    assert "reset and step raise UnsupportedOperation" in results["unsupported_operations"].detail


def test_a_check_that_hangs_fails_and_the_rest_are_skipped():
    try:
        results = run_checks(broken.HangingRead, only=["reading_contract", "stamps_advance"], timeout_s=0.3)
    finally:
        broken.HangingRead.RELEASE.set()
    assert [r.outcome for r in results] == [PASS, FAIL, SKIP]
    assert "hung" in results[1].detail and "hung" in results[2].detail


def test_a_bad_declaration_skips_the_rest():
    results = run_checks(broken.BadDeclaration, reads=READS)
    assert results[0].outcome == FAIL and "smell" in results[0].detail
    assert all(r.outcome == SKIP for r in results[1:])


def test_a_driver_that_cannot_be_configured_is_refused():
    with pytest.raises(ConfigurationError, match="no hand on this port"):
        run_checks(broken.Unconfigurable)
    with pytest.raises(ValueError, match="unknown checks"):
        run_checks("mock", only=["speed"])


def test_the_command_passes_the_mock_by_import_path():
    done = adroit_driver_check("adroit_sim_node.mock_driver:MockDriver")
    assert done.returncode == 0, done.stdout + done.stderr
    lines = done.stdout.splitlines()
    assert [line.split()[1].rstrip(":") for line in lines[:-1]] == list(CHECK_NAMES)
    assert all(line.startswith((PASS, SKIP)) for line in lines[:-1])
    assert "SKIP unsupported_operations: the driver declares both reset and step" in lines
    assert any(line.startswith("PASS read_timing: p50") and "p99" in line for line in lines)
    assert lines[-1].startswith("OK: mock: 10 checks passed, 1 skipped")


def test_the_command_fails_a_broken_driver_naming_the_checks():
    done = adroit_driver_check("broken_driver:BrokenDriver")
    assert done.returncode == 1, done.stdout + done.stderr
    lines = done.stdout.splitlines()
    failed = ["reading_contract", "stamps_advance", "reset", "step"]
    assert lines[-1] == f"FAIL: {len(failed)} of {len(CHECK_NAMES)} checks failed: {', '.join(failed)}"
    assert any(line.startswith("FAIL reading_contract: read 1: q: expected shape (24,), got (23,)")
               for line in lines), lines
    assert any(line.startswith("FAIL stamps_advance: stamps [1000000, 1000000, 1000000] do not advance")
               for line in lines), lines


@pytest.mark.parametrize("driver, message", [("nonexistent", "unknown driver 'nonexistent'"),
                                              ("broken_driver:Unconfigurable", "no hand on this port"),
                                              ("broken_driver:Nothing", "has no 'Nothing'")])
def test_the_command_exits_2_for_a_driver_it_cannot_resolve_or_configure(driver, message):
    done = adroit_driver_check(driver)
    assert done.returncode == 2, done.stdout + done.stderr
    assert message in done.stderr


def test_the_command_is_ros_free_and_has_its_own_help(capsys):
    code = ("import sys; from adroit_learner_node.cli import main; rc = main(['driver', 'check', 'mock', "
            "'--reads', '5']); assert 'rclpy' not in sys.modules, 'rclpy imported'; sys.exit(rc)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                          check=False)
    assert done.returncode == 0, done.stdout + done.stderr
    from adroit_learner_node.cli import COMMANDS, main

    assert "driver" in COMMANDS
    for argv in (["driver", "--help"], ["driver", "check", "--help"]):
        with pytest.raises(SystemExit) as exit_:
            main(argv)
        assert exit_.value.code == 0
    out = capsys.readouterr().out
    assert "adroit driver check" in out and "deactivate_idempotent" in out

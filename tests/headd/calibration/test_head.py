"""``headd calibrate head --unit N`` on three imperfect units, each from its own camera
calibration, scored against ``headd sim truth --unit N``; and its refusals of bad input,
which leave the previous calibration file as it was."""

from __future__ import annotations

import hashlib
import itertools
import json
from concurrent.futures import ThreadPoolExecutor

import pytest

from headd.calibration.file import read_calibration
from tests.conftest import free_port, headd

UNITS = (1, 2, 3)
# The first test calibrates three units' cameras and heads side by side (six processes of
# CPU): about 70 s on two cores with the suite's other worker busy, over 120 s when other
# work loads the machine too (a run with five other sessions' tests beside it).
pytestmark = pytest.mark.timeout(420)
# The targets: 0.02 deg for the vergence zeros, 0.05 deg for pan and tilt, 0.3 mm
# for the baseline. Reached here (docs/calibration.md, "Figures"): vergence within 0.005
# deg, pan and tilt within 0.02 deg, the baseline within 0.04 mm.
VERGENCE_DEG = 0.02
PAN_DEG = 0.05
TILT_DEG = 0.05
BASELINE_MM = 0.3


def calibrate_head(cal, *extra, out=None):
    args = ["calibrate", "head", "--unit", str(cal[0]), "--calibration", str(cal[3]), "--json"]
    if out is not None:
        args += ["--out", str(out)]
    return headd(*args, *extra, timeout=300)


@pytest.fixture(scope="module")
def head_calibration(camera_calibration, tmp_path_factory):
    """unit -> (its camera calibration, the head's summary, the file, stderr), each unit's
    head calibrated once for the module."""
    made: dict[int, tuple] = {}

    def calibrate(unit: int) -> tuple:
        cal = camera_calibration(unit)
        out = tmp_path_factory.mktemp(f"head{unit}") / "head.toml"
        result = calibrate_head(cal, out=out)
        assert result.returncode == 0, result.stderr
        return cal, json.loads(result.stdout), out, result.stderr

    def of(unit: int) -> tuple:
        if not made:
            # The three units' calibrations (each two processes, one after the other) side
            # by side: each waits on its own renders, so together they take about half as
            # long on two cores as one after another.
            with ThreadPoolExecutor(len(UNITS)) as pool:
                made.update(zip(UNITS, pool.map(calibrate, UNITS), strict=True))
        return made[unit]
    return of


@pytest.fixture(params=UNITS, ids=lambda n: f"unit{n}")
def head_of_unit(request, head_calibration):
    return head_calibration(request.param)


@pytest.fixture
def head_of_unit1(head_calibration):
    return head_calibration(1)


def test_the_head_calibration_recovers_a_units_kinematics(head_of_unit):
    (unit, _, truth, _), summary, _, _ = head_of_unit
    zeros, true = summary["zero_offsets_deg"], truth["optical_zero_offsets_deg"]
    for axis, tolerance in (("pan", PAN_DEG), ("tilt", TILT_DEG),
                            ("left_vergence", VERGENCE_DEG), ("right_vergence", VERGENCE_DEG)):
        assert zeros[axis] == pytest.approx(true[axis], abs=tolerance), f"unit {unit} {axis}"
        # Each zero is off by up to 2 deg: the fit found it, not the nominal 0.
        assert abs(zeros[axis]) > 0.0 and summary["std_errors"][f"zero_offsets_deg.{axis}"] < 0.05
    assert summary["baseline_mm"] == pytest.approx(truth["optical_baseline_mm"], abs=BASELINE_MM)
    assert 0.0 < summary["residual_px"] < 0.1
    assert 0.0 < summary["std_errors"]["baseline_mm"] < 0.2


def test_it_shows_progress_and_writes_the_head_table_beside_the_cameras(head_of_unit):
    (unit, _, _, camera_file), summary, out, stderr = head_of_unit
    assert "pose 24/24" in stderr and "fitting" in stderr
    cal, before = read_calibration(out), read_calibration(camera_file)
    assert before.kinematics is None                  # a file of the cameras alone reads
    assert (cal.left.K == before.left.K).all() and (cal.stereo.T == before.stereo.T).all()
    assert cal.kinematics.kinematics.zero_offsets_deg == summary["zero_offsets_deg"]
    assert cal.kinematics.baseline_mm == summary["baseline_mm"]
    assert cal.kinematics.kinematics.left.centre_mm == tuple(summary["left"]["centre_mm"].values())
    # The verdict: in the JSON, and its line last on stderr.
    assert summary["verdict"] == {"good": True, "redo": []}
    assert stderr.strip().splitlines()[-1] == "headd calibrate: good"
    assert cal.cameras == f"simulated unit {unit}"    # kept from the cameras' file


def test_a_head_fit_over_its_bounds_is_redo_naming_each(head_of_unit1):
    # The bounds of docs/calibration.md ("The verdict") on unit 1's own fit, moved past
    # them one by one: the residual, a vergence zero's and the baseline's standard error.
    from dataclasses import replace

    from headd.calibration.verdict import head_verdict

    _, _, out, _ = head_of_unit1
    fit = read_calibration(out).kinematics
    assert head_verdict(fit).line() == "good"
    worse = replace(fit, residual_px=0.15, baseline_std_mm=0.4,
                    std_errors={**fit.std_errors, "zero_left_vergence": 0.03})
    line = head_verdict(worse).line()
    assert line == ("redo: the residual 0.150 px is over 0.1 px: something moved during the "
                    "poses, or the board is not flat; the left_vergence zero's standard error "
                    "0.030 deg is over 0.02 deg; the baseline's standard error 0.40 mm is over "
                    "0.3 mm")


def digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture
def previous(camera_calibration, tmp_path):
    cal = camera_calibration(1)
    out = tmp_path / "cal.toml"
    out.write_bytes(cal[3].read_bytes())
    return cal, out, digest(out)


def poses_file(tmp_path, rows):
    path = tmp_path / "poses.txt"
    path.write_text("".join(" ".join(str(v) for v in row) + "\n" for row in rows))
    return str(path)


def refused(result, previous_file, previous_digest, *words):
    assert result.returncode == 2, result.stderr
    assert result.stdout == ""
    line = result.stderr.strip().splitlines()[-1]
    assert "Traceback" not in result.stderr
    for word in words:
        assert word in line, line
    assert digest(previous_file) == previous_digest


def test_too_few_poses_are_refused(previous, tmp_path):
    cal, out, before = previous
    result = calibrate_head(cal, "--poses", poses_file(tmp_path, [(0, 0, 2, 2)] * 3), out=out)
    refused(result, out, before, "3 poses are too few", "at least 8")


def test_a_pose_that_loses_the_board_is_refused(previous, tmp_path):
    cal, out, before = previous
    rows = [(0, 0, 2, 2 + i) for i in range(8)]
    rows[3] = (30, 0, 2, 2)
    result = calibrate_head(cal, "--poses", poses_file(tmp_path, rows), out=out)
    refused(result, out, before, "does not see the whole board, sharp, at pose 4", "--poses")


def test_poses_that_never_turn_the_vergences_are_refused(previous, tmp_path):
    cal, out, before = previous
    rows = [(p, t, 2, 2) for p, t in itertools.product((-4, 0, 4), (-9, -3, 3, 9))]
    result = calibrate_head(cal, "--poses", poses_file(tmp_path, rows), out=out)
    refused(result, out, before, "unobservable", "centre_right", "each vergence")


def test_a_fit_that_does_not_converge_is_refused(previous, camera_calibration, tmp_path):
    # Unit 2's cameras on unit 1, in a file that does not say which cameras it is of (a
    # file that says so is refused by name before anything moves: test_simulated.py):
    # taken to be unit 1's, and the corners fit no head of sensible parameters.
    _, out, before = previous
    unit1, other = camera_calibration(1), camera_calibration(2)
    unrecorded = tmp_path / "unrecorded.toml"
    unrecorded.write_text("".join(line for line in other[3].read_text().splitlines(True)
                                  if not line.startswith("cameras = ")))
    result = calibrate_head((unit1[0], None, None, unrecorded), out=out)
    refused(result, out, before, "did not converge", "calibration is of this head")
    assert "taken to be of simulated unit 1" in result.stderr


def test_depth_on_a_unit_holds_with_its_head_calibrated(head_of_unit):
    # With their cameras calibrated alone, unit 1 fixates no point and units 2 and 3 are
    # 45-52 % off; with the head's calibration (encoder zeros, mountings rectified,
    # baseline) too, each meets the target. The truth is the distance of the
    # point the calibrated fixation centres (the remapped centre's raw pixel).
    (unit, _, _, _), _, head_file, _ = head_of_unit
    result = headd("explore", "--scene", "lab", "--unit", str(unit), "--calibration",
                   str(head_file), "--json", timeout=300)
    assert result.returncode == 0, result.stderr
    points = json.loads(result.stdout)["points"]
    errors = sorted(abs(p["z_mm"] - p["z_true_mm"]) / p["z_true_mm"] for p in points)
    # 17, 22 and 21 points (docs/calibration.md); with the paper's confidence thresholds
    # unit 3, the noisiest, kept 3.
    assert len(errors) >= 12, f"unit {unit}: {len(errors)} points"
    assert errors[len(errors) // 2] <= 0.005 and errors[-1] <= 0.02, f"unit {unit}"


def test_calibrating_again_from_a_head_calibrated_file_measures_the_same(head_of_unit1, tmp_path):
    # The fit sees the cameras' frames as they are, not turned by the table already there.
    cal, summary, out, _ = head_of_unit1
    again = calibrate_head((cal[0], None, None, out), out=tmp_path / "again.toml")
    assert again.returncode == 0, again.stderr
    second = json.loads(again.stdout)
    for side in ("left", "right"):
        assert second[side]["pitch_deg"] == pytest.approx(summary[side]["pitch_deg"], abs=0.01)
        assert second[side]["roll_deg"] == pytest.approx(summary[side]["roll_deg"], abs=0.01)


def check(path, *extra, unit=1):
    return headd("calibrate", "check", "--unit", str(unit), "--calibration", str(path), "--json",
                 *extra, timeout=120)


def test_check_passes_an_untouched_unit_and_finds_a_bumped_camera(head_of_unit1):
    cal, _, out, _ = head_of_unit1
    untouched = check(out)
    assert untouched.returncode == 0, untouched.stderr
    result = json.loads(untouched.stdout)
    assert result["holds"] and result["residual_px"] < 0.1 and result["poses"] == 6
    for side, deg in (("left", 0.5), ("right", -0.5)):
        bumped = check(out, "--bump", f"{side}:{deg}")
        assert bumped.returncode == 1, bumped.stderr
        result = json.loads(bumped.stdout)
        assert not result["holds"] and result["off"] == [side]
        assert result[f"{side}_rms_px"] > 3.0
        assert f"the {side} camera's corners" in bumped.stderr.strip().splitlines()[-1]


def test_check_wants_a_head_calibration(camera_calibration):
    result = check(camera_calibration(1)[3])
    assert result.returncode == 2
    assert "no [head_calibration]" in result.stderr and "headd calibrate head" in result.stderr


def test_headd_run_fixates_in_true_angles_with_a_head_calibration(head_of_unit1, tmp_path):
    """The daemon's explorer applies the whole file: unit 1's depth, through the daemon's
    own path (``headd run --once``), meets the target headd explore does (no point
    converges with its cameras' calibration alone); and it says nothing at start of a
    part left out."""
    from headd.calibration.camera import uncalibrated_note
    from headd.config import default_config, with_calibration

    (unit, _, _, _), _, out, _ = head_of_unit1
    assert uncalibrated_note(with_calibration(default_config(), str(out))) is None
    fast = tmp_path / "fast.toml"                 # the moves' waits leapt over
    fast.write_text('[sim]\ntime = "fast"\n')
    result = headd("run", "--once", "--config", str(fast), "--unit", str(unit),
                   "--calibration", str(out), "--listen", f"tcp/127.0.0.1:{free_port()}",
                   timeout=300)
    assert result.returncode == 0, result.stderr
    # The depth table: azimuth, elevation, Z, true Z, "error %", cycles; then a summary.
    rows = [line.split() for line in result.stdout.splitlines()[1:-1]]
    errors = sorted(float(row[4]) / 100 for row in rows if row[4] != "-")
    assert len(errors) >= 10, result.stdout
    assert errors[len(errors) // 2] <= 0.005 and errors[-1] <= 0.02, result.stdout


def test_the_configs_own_head_is_calibrated_and_checked(head_calibration, tmp_path):
    """Without --unit, calibrate head and check drive the config's own controller and
    cameras (here the simulator's, unit 2, the board standing in its 'board' scene as an
    operator sets it, on the fast clock): homed, moved, grabbed, the axes stopped."""
    (_, _, _, camera_file), by_unit, _, _ = head_calibration(2)
    config = tmp_path / "head.toml"
    config.write_text('[cameras]\nscene = "board"\n[sim]\nunit = 2\ntime = "fast"\n')
    out = tmp_path / "live.toml"
    result = headd("calibrate", "head", "--config", str(config), "--calibration",
                   str(camera_file), "--out", str(out), "--json", timeout=180)
    assert result.returncode == 0, result.stderr
    assert "homing the axes" in result.stderr and "pose 24/24" in result.stderr
    live = json.loads(result.stdout)
    for axis, zero in by_unit["zero_offsets_deg"].items():
        # The same unit through another path: only the frames' noise differs.
        assert live["zero_offsets_deg"][axis] == pytest.approx(zero, abs=0.02), axis
    assert live["baseline_mm"] == pytest.approx(by_unit["baseline_mm"], abs=0.1)
    checked = headd("calibrate", "check", "--config", str(config), "--calibration", str(out),
                    "--json", timeout=120)
    assert checked.returncode == 0, checked.stderr
    assert json.loads(checked.stdout)["holds"] is True


def test_the_soft_limits_go_with_the_angles_into_true_angles():
    """The explorer plans in true angles; the controller checks readings (read = true +
    offset): in true angles each limit lies the zero offset lower."""
    from dataclasses import replace

    from headd.calibration.headfit import HeadFit
    from headd.calibration.motion import with_kinematics
    from headd.drivers.kinematics import Kinematics
    from headd.drivers.model import KIEL

    zeros = {"pan": 1.5, "tilt": -0.5, "left_vergence": 2.0, "right_vergence": -1.0}
    fit = HeadFit(Kinematics(zeros), 0.04, {}, 250.2, 0.03, 24, 10)

    class Cameras:
        calibration = type("Cal", (), {"kinematics": fit})()

    motion, model, _ = with_kinematics(Cameras(), object(), KIEL, None)
    for name, offset in zeros.items():
        spec, true = KIEL.axes[name], model.axes[name]
        assert (true.min_deg, true.max_deg) == (spec.min_deg - offset, spec.max_deg - offset)
        # The true angle at the limit is the reading at the limit.
        assert motion.to_readings({name: true.max_deg})[name] == pytest.approx(spec.max_deg)
    assert model.geometry.baseline_mm == 250.2 and model.uncertainty.baseline_mm == 0.03
    assert replace(model, axes=KIEL.axes, geometry=KIEL.geometry,
                   uncertainty=KIEL.uncertainty) == KIEL


def test_a_pose_at_a_limit_is_not_rounded_beyond_it():
    from dataclasses import replace

    from headd.calibration.head import _at_count
    from headd.drivers.model import HUMANOID

    pan = replace(HUMANOID.axes["pan"], max_deg=10.05)     # 0.18 deg a count: 55.8 counts
    assert _at_count(pan, 10.05) == pytest.approx(55 * 0.18)
    assert pan.within_limits(_at_count(pan, 10.05))
    assert _at_count(pan, 4.0) == pytest.approx(22 * 0.18)  # the nearest count otherwise


def test_the_configs_simulated_head_must_show_the_board(tmp_path, camera_calibration):
    cal = camera_calibration(1)[3]
    config = tmp_path / "lab.toml"
    config.write_text('[cameras]\nscene = "lab"\n[sim]\nunit = 1\n')
    result = headd("calibrate", "head", "--config", str(config), "--calibration", str(cal),
                   timeout=60)
    assert result.returncode == 2 and 'scene = "board"' in result.stderr
    board = tmp_path / "board.toml"
    board.write_text('[cameras]\nscene = "board"\n[sim]\nunit = 1\n')
    result = headd("calibrate", "head", "--config", str(board), "--calibration", str(cal),
                   "--board-distance", "400", timeout=60)
    assert result.returncode == 2 and "1000 mm ahead" in result.stderr

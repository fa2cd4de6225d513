"""The look-up tables: what a build stores, how it is read online, and what is refused."""

from __future__ import annotations

import json
import math
import re
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from autonomy.lookup.attainable import bin_initial_state
from autonomy.lookup.build import build_tables
from autonomy.lookup.frames import leg_frame, loiter_frame
from autonomy.lookup.spec import DEFAULT_SPEC_FILE, TableSpec, load_spec
from autonomy.lookup.store import MANIFEST, StaleTableError, TableError, canonical_sha256, open_table_dir
from autonomy.lookup.tables import LookupTables, ensure_tables
from bridge.errors import ConfigError
from vehicle_model import CurrentField, ModelCoefficients, integrate, load_vehicle_params, straight_run_rpm
from vehicle_model.params import DEFAULT_VEHICLE_FILE

SMALL = DEFAULT_SPEC_FILE.parent / "remus100-small.toml"
STILL = CurrentField()


def _private_spec(folder: Path) -> Path:
    """The small spec and the vehicle file copied where a test may change them."""
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copy(DEFAULT_VEHICLE_FILE, folder / "vehicle.toml")
    text = SMALL.read_text(encoding="utf-8").replace('"../config/vehicles/remus100.toml"', '"vehicle.toml"')
    (folder / "spec.toml").write_text(text, encoding="utf-8")
    return folder / "spec.toml"


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> tuple[TableSpec, Path, dict[str, Any]]:
    folder = tmp_path_factory.mktemp("tables")
    spec = load_spec(_private_spec(folder))
    manifest = build_tables(spec, folder / "built", jobs=1, progress=False)
    return spec, folder / "built", manifest


@pytest.fixture(scope="module")
def tables(built: tuple[TableSpec, Path, dict[str, Any]]) -> LookupTables:
    return LookupTables.open(built[1], built[0])


@pytest.fixture(scope="module")
def k() -> ModelCoefficients:
    return load_vehicle_params().coefficients


def _integrate_sequences(
    tables: LookupTables, x0: np.ndarray, k: ModelCoefficients, current: CurrentField = STILL
) -> np.ndarray:
    """Direct integration of every candidate from x0, with the commands the table gives there: end states (8, K)."""
    h = tables.spec.horizon
    cloud = tables.body_cloud(x0[3], x0[4], x0[5], x0[7])
    x = np.repeat(x0[:, None], tables.n_candidates, axis=1)
    for j, cmd in enumerate((cloud.first_command, cloud.last_command)):  # two segments in the small spec
        x = integrate(x, cmd.T, h.steps_per_segment, h.dt_s, k, current, t0_s=j * h.delta_s).final
    return x


def _bin_state(tables: LookupTables, u: float, sideslip: float, r: float, d: float, k: ModelCoefficients) -> np.ndarray:
    return bin_initial_state(u, sideslip, r, d, k, tables.sideslip_per_yaw_rate_m)


# ------------------------------------------------------------------ attainable sets


def test_table_read_at_a_pose_equals_integrating_from_that_pose(tables: LookupTables, k: ModelCoefficients) -> None:
    u, w, r, d = 1.5, 0.1, -0.2, math.radians(13.6)  # a bin point: no interpolation error
    x0 = _bin_state(tables, u, w, r, d, k)
    x0[:3] = [120.0, -40.0, 2.5]
    direct = _integrate_sequences(tables, x0, k)
    c = tables.candidates(120.0, -40.0, 2.5, u, x0[4], r, d)
    assert not c.clamped
    err = np.abs(c.pose[-1] - direct[:3]).max()
    assert err < 1e-5, f"table and integration differ by {err:.3g}"  # float32 storage


def test_current_drifts_every_sample_by_current_times_time(tables: LookupTables, k: ModelCoefficients) -> None:
    x0 = _bin_state(tables, 1.5, 0.0, 0.0, 0.0, k)
    current = CurrentField(0.2, -0.3)
    direct = _integrate_sequences(tables, x0, k, current)
    c = tables.candidates(0.0, 0.0, 0.0, 1.5, 0.0, 0.0, 0.0, (0.2, -0.3))
    still = tables.candidates(0.0, 0.0, 0.0, 1.5, 0.0, 0.0, 0.0)
    t = np.broadcast_to(c.sample_times_s[:, None], c.pose[:, 0].shape)
    np.testing.assert_allclose(c.pose[:, 0] - still.pose[:, 0], 0.2 * t, atol=1e-12)
    np.testing.assert_allclose(c.pose[:, 1] - still.pose[:, 1], -0.3 * t, atol=1e-12)
    assert np.abs(c.pose[-1, :2] - direct[:2]).max() < 1e-5


def test_velocity_between_bins_is_interpolated_close_to_integration(tables: LookupTables, k: ModelCoefficients) -> None:
    x0 = _bin_state(tables, 1.3, 0.03, 0.07, 0.1, k)
    direct = _integrate_sequences(tables, x0, k)
    c = tables.candidates(0.0, 0.0, 0.0, *x0[3:6], x0[7])
    err = np.hypot(*(c.pose[-1, :2] - direct[:2]))
    assert err.max() < 0.5, f"end-point error {err.max():.3f} m over a {tables.spec.horizon.horizon_s} s horizon"
    assert np.sqrt(np.mean(err**2)) < 0.15


def test_build_records_the_bin_interpolation_error(built: tuple[TableSpec, Path, dict[str, Any]]) -> None:
    figures = built[2]["bin_interpolation"]
    assert 0.0 < figures["end_position_error_m_rms"] < 0.3
    assert figures["end_position_error_m_max"] >= figures["end_position_error_m_rms"]


def test_velocity_outside_the_bins_is_clamped_and_flagged(tables: LookupTables) -> None:
    assert tables.candidates(0.0, 0.0, 0.0, 3.5, 0.0, 0.0, 0.0).clamped
    assert not tables.candidates(0.0, 0.0, 0.0, 1.7, 0.0, 0.0, 0.0).clamped


def test_first_command_is_the_first_control_of_each_sequence_relative_to_the_holding_rate(
    tables: LookupTables, k: ModelCoefficients
) -> None:
    n = len(tables.controls)
    cloud = tables.body_cloud(1.5, 0.0, 0.0, 0.0)  # a bin point: the base is that bin's straight-run rate
    factor, rudder = tables.controls[5]
    np.testing.assert_allclose(cloud.first_command[5 * n], [factor * straight_run_rpm(1.5, k), rudder])
    assert cloud.first_command.shape == (tables.n_candidates, 2)


def test_every_speed_has_a_candidate_that_holds_it(tables: LookupTables, k: ModelCoefficients) -> None:
    steady = np.all(tables.controls[tables.sequences] == [1.0, 0.0], axis=(1, 2))  # factor 1, rudder 0, twice
    hold = int(np.flatnonzero(steady)[0])
    for u in (1.1, 1.5, 1.9):  # between bins too: the base rate is interpolated with the trajectories
        cloud = tables.body_cloud(u, 0.0, 0.0, 0.0)
        assert abs(cloud.first_command[hold, 0] - straight_run_rpm(u, k)) < 0.02 * straight_run_rpm(u, k)
        assert abs(cloud.velocity[0, hold] - u) < 0.01, f"from {u} m/s it ends at {cloud.velocity[0, hold]:.3f}"


def test_control_cost_is_smallest_for_trim_thrust_and_no_rudder(tables: LookupTables) -> None:
    cost = tables.body_cloud(1.5, 0.0, 0.0, 0.0).control_cost
    best = tables.controls[tables.sequences[np.argmin(cost)]]
    np.testing.assert_allclose(best, [[1.0, 0.0], [1.0, 0.0]])  # the holding rate, rudder amidships


# ------------------------------------------------------------------ Proposition 2


def test_proposition2_measured_distance_is_within_its_bound(
    built: tuple[TableSpec, Path, dict[str, Any]], tables: LookupTables
) -> None:
    p2 = built[2]["proposition2"]
    measured = open_table_dir(built[1]).arrays["prop2_measured"]
    assert measured.shape == tables.spec.bin_shape
    assert (measured > 0).all()  # the finer grid does reach further
    assert measured.max() <= p2["bound"], f"measured {measured.max():.3g} > bound {p2['bound']:.3g}"
    assert p2["holds"] and p2["eps"] > 0 and p2["K"] > 0 and p2["K_f"] > 0


def test_a_finer_control_grid_shrinks_the_measured_distance(tmp_path: Path) -> None:
    from autonomy.lookup.proposition2 import control_grids, measured_hausdorff

    k = load_vehicle_params().coefficients
    x0 = bin_initial_state(1.5, 0.0, 0.0, 0.0, k, 0.0)
    scale = np.array([1.0, 1.0, 0.1, 0.1, 0.1, 0.02, 100.0, 0.05])
    coarse_fig = measured_hausdorff(
        x0, *control_grids(np.array([1000.0, 2000.0]), np.radians([-13.6, 13.6]), 4, k), 2.0, 0.05, k, scale
    )
    fine_fig = measured_hausdorff(
        x0,
        *control_grids(np.linspace(1000.0, 2000.0, 5), np.radians(np.linspace(-13.6, 13.6, 5)), 4, k),
        2.0,
        0.05,
        k,
        scale,
    )
    assert fine_fig[0] < coarse_fig[0]  # scaled full state
    assert fine_fig[1] < coarse_fig[1]  # end positions, m


# ------------------------------------------------------------------ value functions


def test_value_iteration_reports_iterations_and_converges(
    built: tuple[TableSpec, Path, dict[str, Any]],
) -> None:
    vis = {f"straight at {v} m/s": f for v, f in built[2]["value_iteration"]["straight"].items()}
    assert len(vis) == len(built[0].value.straight.speeds_mps)  # one value function per reference speed
    vis["loiter"] = built[2]["value_iteration"]["loiter"]
    for name, vi in vis.items():
        assert vi["converged"], f"{name}: residual {vi['relative_residual']:.3g}"
        assert vi["iterations"] >= 2
        assert vi["relative_residual"] <= built[0].value.straight.tolerance


def test_straight_value_is_least_on_the_reference(tables: LookupTables) -> None:
    vt = tables.straight_value
    pts = vt.grid.points()
    best = pts[np.argmin(np.asarray(vt.values).ravel())]
    np.testing.assert_allclose(best, [0.0, 0.0, 0.0], atol=1e-9)


def test_straight_value_grows_with_cross_track_error_and_heading_error(tables: LookupTables) -> None:
    vt = tables.straight_value
    e = vt(np.array([[0.0, 0.0, 0.0], [5.0, 0.0, 0.0], [15.0, 0.0, 0.0], [0.0, 0.0, 1.0]]))
    assert e[0] < e[1] < e[2]
    assert e[0] < e[3]


def test_straight_value_is_mirror_symmetric_about_the_leg(tables: LookupTables) -> None:
    vt = tables.straight_value
    rng = np.random.default_rng(5)
    z = np.column_stack([rng.uniform(-25, 25, 400), rng.uniform(-25, 25, 400), rng.uniform(-3, 3, 400)])
    mirrored = z * np.array([-1.0, 1.0, -1.0])
    a, b = vt(z), vt(mirrored)
    # the Kuhn triangulation is not itself mirror-symmetric, so the symmetry is that of the solve; its
    # interpolation error grows with V's curvature, which the along-track weight of 0.5 (was 0.05) steepens
    worst = np.abs(a - b).max() / np.abs(a).max()
    assert worst < 0.03, f"mirror asymmetry {100 * worst:.2f} % of max V"


def test_value_outside_the_grid_keeps_growing(tables: LookupTables) -> None:
    vt = tables.straight_value
    inside, edge, beyond = vt(np.array([[20.0, 0.0, 0.0], [30.0, 0.0, 0.0], [45.0, 0.0, 0.0]]))
    assert inside < edge < beyond


def test_loiter_value_is_least_on_the_circle_heading_along_the_tangent(tables: LookupTables) -> None:
    vt = tables.loiter_value
    pts = vt.grid.points()
    best = pts[np.argmin(np.asarray(vt.values).ravel())]
    np.testing.assert_allclose(best, [0.0, 0.0], atol=1e-9)


def test_leg_frame_measures_cross_track_to_starboard_and_along_track_from_the_reference() -> None:
    z = leg_frame(np.array([10.0]), np.array([3.0]), np.array([0.2]), (0.0, 0.0), 0.0, 4.0)
    np.testing.assert_allclose(z, [[3.0, 6.0, 0.2]])
    east_leg = leg_frame(np.array([2.0]), np.array([10.0]), np.array([math.pi / 2]), (0.0, 0.0), math.pi / 2, 0.0)
    np.testing.assert_allclose(east_leg, [[-2.0, 10.0, 0.0]], atol=1e-12)  # north of an eastward leg is port


def test_loiter_frame_tangent_is_clockwise() -> None:
    z = loiter_frame(np.array([25.0]), np.array([0.0]), np.array([math.pi / 2]), (0.0, 0.0), 25.0)
    np.testing.assert_allclose(z, [[0.0, 0.0]], atol=1e-12)  # due north of the centre, heading east


# ------------------------------------------------------------------ storage and refusal


def _copy(built: tuple[TableSpec, Path, dict[str, Any]], tmp_path: Path) -> Path:
    dst = tmp_path / "copy"
    shutil.copytree(built[1], dst)
    return dst


def test_intact_table_opens_memory_mapped(built: tuple[TableSpec, Path, dict[str, Any]]) -> None:
    stored = open_table_dir(built[1], built[0])
    assert isinstance(stored.arrays["pose"], np.memmap)
    assert not stored.arrays["pose"].flags.writeable


def test_missing_manifest_is_refused(built: tuple[TableSpec, Path, dict[str, Any]], tmp_path: Path) -> None:
    d = _copy(built, tmp_path)
    (d / MANIFEST).unlink()
    with pytest.raises(TableError, match=r"manifest\.json: no table manifest here"):
        open_table_dir(d, built[0])


def test_missing_tables_name_the_command_that_builds_them_there(
    built: tuple[TableSpec, Path, dict[str, Any]], tmp_path: Path
) -> None:
    expected = f"build the tables with: rasauv tables build {built[0].path} --out {tmp_path / 'absent'}"
    with pytest.raises(TableError, match=re.escape(expected)):
        LookupTables.open(tmp_path / "absent", built[0])


def test_open_without_a_directory_looks_in_the_default_table_dir(
    built: tuple[TableSpec, Path, dict[str, Any]], monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    shutil.copytree(built[1], tmp_path / built[0].name)
    monkeypatch.setenv("RASAUV_TABLES", str(tmp_path))
    assert LookupTables.open(spec=built[0]).manifest["spec_sha256"] == built[2]["spec_sha256"]


def test_missing_array_is_refused_with_how_to_rebuild(
    built: tuple[TableSpec, Path, dict[str, Any]], tmp_path: Path
) -> None:
    d = _copy(built, tmp_path)
    (d / "pose.npy").unlink()
    with pytest.raises(TableError, match=r"pose\.npy: array file missing; rebuild it with: rasauv tables build"):
        open_table_dir(d, built[0])


def test_truncated_array_is_refused(built: tuple[TableSpec, Path, dict[str, Any]], tmp_path: Path) -> None:
    d = _copy(built, tmp_path)
    data = (d / "velocity.npy").read_bytes()
    (d / "velocity.npy").write_bytes(data[:-100])
    with pytest.raises(TableError, match=r"velocity\.npy: \d+ bytes, the manifest says \d+ \(truncated\?\)"):
        open_table_dir(d, built[0])


def test_altered_array_is_refused(built: tuple[TableSpec, Path, dict[str, Any]], tmp_path: Path) -> None:
    d = _copy(built, tmp_path)
    data = bytearray((d / "v_straight.npy").read_bytes())
    data[-1] ^= 0x01
    (d / "v_straight.npy").write_bytes(bytes(data))
    with pytest.raises(TableError, match=r"v_straight\.npy: contents differ from the manifest's SHA-256"):
        open_table_dir(d, built[0])


def test_newer_format_is_refused(built: tuple[TableSpec, Path, dict[str, Any]], tmp_path: Path) -> None:
    d = _copy(built, tmp_path)
    m = json.loads((d / MANIFEST).read_text())
    m["format_version"] = 99
    (d / MANIFEST).write_text(json.dumps(m))
    with pytest.raises(TableError, match=r"table format 99 is newer than this rasauv reads"):
        open_table_dir(d, built[0])


def test_table_from_another_spec_is_refused(built: tuple[TableSpec, Path, dict[str, Any]], tmp_path: Path) -> None:
    other = _private_spec(tmp_path / "other")
    other.write_text(other.read_text().replace("discount = 0.97", "discount = 0.96", 1))
    with pytest.raises(TableError, match=r"built from another table spec than .*spec\.toml"):
        open_table_dir(built[1], load_spec(other))


def test_table_from_another_vehicle_file_is_refused(built: tuple[TableSpec, Path, dict[str, Any]]) -> None:
    vehicle = built[0].vehicle_path
    original = vehicle.read_text()
    try:
        vehicle.write_text(original.replace("N_rr = -94.0", "N_rr = -90.0"))
        with pytest.raises(TableError, match=r"built from another vehicle parameter file than .*vehicle\.toml"):
            open_table_dir(built[1], built[0])
    finally:
        vehicle.write_text(original)


def test_same_spec_builds_byte_identical_arrays_whatever_the_job_count(
    built: tuple[TableSpec, Path, dict[str, Any]], tmp_path: Path
) -> None:
    again = build_tables(built[0], tmp_path / "again", jobs=2, progress=False)
    first = {name: e["sha256"] for name, e in built[2]["arrays"].items()}
    second = {name: e["sha256"] for name, e in again["arrays"].items()}
    assert first == second


def test_ensure_tables_builds_once_when_absent(tmp_path: Path) -> None:
    spec_path = _private_spec(tmp_path / "fresh")
    out = tmp_path / "fresh" / "built"
    t = ensure_tables(spec_path, out, jobs=1, progress=False)
    assert t.n_candidates == 81
    stamp = (out / MANIFEST).stat().st_mtime_ns
    ensure_tables(spec_path, out, jobs=1, progress=False)
    assert (out / MANIFEST).stat().st_mtime_ns == stamp


def test_ensure_tables_rebuilds_a_stale_table(built: tuple[TableSpec, Path, dict[str, Any]], tmp_path: Path) -> None:
    spec_path = _private_spec(tmp_path / "stale")
    out = tmp_path / "stale" / "built"
    ensure_tables(spec_path, out, jobs=1, progress=False)
    spec_path.write_text(spec_path.read_text().replace("discount = 0.97", "discount = 0.96", 1))
    ensure_tables(spec_path, out, jobs=1, progress=False)
    open_table_dir(out, load_spec(spec_path))  # current again


def test_spec_errors_name_the_file_and_key(tmp_path: Path) -> None:
    spec_path = _private_spec(tmp_path / "bad")
    spec_path.write_text(spec_path.read_text().replace("segments = 2", "segments = 2\nsegmnts = 3"))
    with pytest.raises(ConfigError, match=r"(?s)spec\.toml: invalid table spec.*\[horizon\.segmnts\] unknown key"):
        load_spec(spec_path)


def test_spec_horizon_must_be_whole_steps(tmp_path: Path) -> None:
    spec_path = _private_spec(tmp_path / "steps")
    spec_path.write_text(spec_path.read_text().replace("delta_s = 2.0", "delta_s = 2.01"))
    with pytest.raises(ConfigError, match=r"delta_s \(2\.01\) must be a whole number of dt_s"):
        load_spec(spec_path)


def _spec_variant(tmp_path: Path, old: str, new: str) -> Path:
    spec_path = _private_spec(tmp_path / "variant")
    text = spec_path.read_text()
    assert old in text, f"fixture text {old!r} not in the small spec"
    spec_path.write_text(text.replace(old, new, 1))
    return spec_path


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        (
            "rudder_deg = [-13.6, 0.0, 13.6]\n\n[horizon]",
            "rudder_deg = [-45.0, 0.0, 45.0]\n\n[horizon]",
            r"\[controls.rudder_deg\] 45 deg is beyond the rudder's limit of 13.6 deg .*max_deg",
        ),
        (
            "rpm_factor = [0.7, 1.0, 1.3]",
            "rpm_factor = [1.0, 5.0, 9.0]",
            r"\[controls.rpm_factor\] 9 times the holding rate .* beyond the propeller's 2400 rpm .*rpm_max",
        ),
    ],
    ids=["rudder", "propeller"],
)
def test_a_spec_of_controls_the_vehicle_cannot_fly_is_refused_naming_the_key_and_limit(
    old: str, new: str, message: str, tmp_path: Path
) -> None:
    with pytest.raises(ConfigError, match=message):
        load_spec(_spec_variant(tmp_path, old, new))


def test_a_table_name_is_a_name_not_a_path(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"\[name\] String should match pattern"):
        load_spec(_spec_variant(tmp_path, 'name = "remus100-small"', 'name = "../../evil"'))


def test_a_bin_axis_needs_two_levels(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"\[bins.u_mps\] List should have at least 2 items"):
        load_spec(_spec_variant(tmp_path, "u_mps = [1.0, 1.5, 2.0]", "u_mps = [1.5]"))


def test_a_spec_too_large_to_build_in_memory_is_refused_before_building(tmp_path: Path) -> None:
    huge = "cross_track_m = [-30.0, 30.0, 200001]"  # a value grid of 100 M points
    with pytest.raises(ConfigError, match=r"needs about .* GB for the value iteration's grid\), more than half"):
        load_spec(_spec_variant(tmp_path, "cross_track_m = [-30.0, 30.0, 21]", huge))


def test_a_boolean_or_a_string_is_not_a_number_in_a_spec(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"\[horizon.delta_s\] Input should be a valid number"):
        load_spec(_spec_variant(tmp_path, "delta_s = 2.0", "delta_s = true"))
    with pytest.raises(ConfigError, match=r"\[horizon.segments\] Input should be a valid integer"):
        load_spec(_spec_variant(tmp_path / "2", "segments = 2", 'segments = "2"'))


def test_bin_simplex_weights_are_barycentric_for_the_query() -> None:
    from autonomy.lookup.bins import bin_simplex

    axes = (np.array([0.0, 0.5, 1.0, 2.5]), np.array([-0.1, 0.0, 0.1]), np.array([-0.2, 0.2]))
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = [rng.uniform(0.0, 2.5), rng.uniform(-0.1, 0.1), rng.uniform(-0.2, 0.2)]
        sx = bin_simplex(axes, q)
        assert not sx.clamped and (sx.weight >= -1e-12).all()
        np.testing.assert_allclose(sx.weight.sum(), 1.0)
        np.testing.assert_allclose(sx.weight @ grid[sx.flat_index], q, atol=1e-12)
    assert bin_simplex(axes, [3.0, 0.0, 0.0]).clamped


def test_table_from_another_builder_is_refused_and_rebuilt_when_needed(
    built: tuple[TableSpec, Path, dict[str, Any]], tmp_path: Path
) -> None:
    d = _copy(built, tmp_path)
    m = json.loads((d / MANIFEST).read_text())
    m["builder_sha256"] = "0" * 64  # as if built by an older table builder, which signed its manifest
    m["manifest_sha256"] = canonical_sha256(m)
    (d / MANIFEST).write_text(json.dumps(m))
    with pytest.raises(StaleTableError, match=r"built from another table builder than this rasauv's"):
        open_table_dir(d, built[0])
    t = ensure_tables(built[0].path, d, jobs=1, progress=False)
    assert t.manifest["builder_sha256"] != "0" * 64


def test_an_edited_figure_in_the_manifest_is_refused(
    built: tuple[TableSpec, Path, dict[str, Any]], tmp_path: Path
) -> None:
    d = _copy(built, tmp_path)
    m = json.loads((d / MANIFEST).read_text())
    m["proposition2"]["measured_position_m_max"] = 50.0  # the figure that once sized the tube
    (d / MANIFEST).write_text(json.dumps(m, indent=2))
    with pytest.raises(TableError, match=r"manifest.json: contents differ from its manifest_sha256 \(altered\)"):
        open_table_dir(d, built[0])


def test_a_manifest_rewritten_without_changing_a_value_still_opens(
    built: tuple[TableSpec, Path, dict[str, Any]], tmp_path: Path
) -> None:
    d = _copy(built, tmp_path)
    m = json.loads((d / MANIFEST).read_text())
    (d / MANIFEST).write_text(json.dumps(m, indent=7, sort_keys=False))  # another layout, the same values
    assert open_table_dir(d, built[0]).manifest == m


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda m: m.update(arrays=list(m["arrays"])), r"\[arrays\] Input should be a valid dictionary"),
        (lambda m: m["arrays"]["pose"].pop("sha256"), r"\[arrays.pose.sha256\] Field required"),
        (lambda m: m.update(format_version="3"), r"\[format_version\] must be an integer, got '3'"),
    ],
    ids=["arrays a list", "an entry without its sha256", "format_version a string"],
)
def test_a_malformed_manifest_is_a_table_error_naming_the_key(
    edit: Any, message: str, built: tuple[TableSpec, Path, dict[str, Any]], tmp_path: Path
) -> None:
    d = _copy(built, tmp_path)
    m = json.loads((d / MANIFEST).read_text())
    edit(m)
    (d / MANIFEST).write_text(json.dumps(m))
    with pytest.raises(TableError, match=message):
        open_table_dir(d, built[0])


def test_building_into_an_existing_file_is_refused_before_any_work(
    built: tuple[TableSpec, Path, dict[str, Any]], tmp_path: Path
) -> None:
    target = tmp_path / "a_file"
    target.write_text("not a directory")
    with pytest.raises(TableError, match=r"a_file: exists and is not a directory"):
        build_tables(built[0], target, jobs=1, progress=False)


def _values(t: LookupTables) -> list[np.ndarray]:
    """Everything the controllers read from a table, the manifest's figures included."""
    arrays = [np.asarray(a) for _, a in sorted(open_table_dir(t.directory).arrays.items())]
    return [*arrays, np.array([t.position_error_m, t.sideslip_per_yaw_rate_m, t.proposition2_measured])]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_any_edit_of_any_byte_is_refused_or_changes_nothing_the_controller_reads(
    data: st.DataObject, built: tuple[TableSpec, Path, dict[str, Any]], tmp_path_factory: pytest.TempPathFactory
) -> None:
    d = _copy(built, tmp_path_factory.mktemp("edit"))
    before = _values(LookupTables.open(d, built[0]))
    files = sorted(p for p in d.iterdir() if p.is_file())
    target = data.draw(st.sampled_from(files), label="file")
    content = bytearray(target.read_bytes())
    at = data.draw(st.integers(0, len(content) - 1), label="offset")
    new = data.draw(st.integers(0, 255).filter(lambda b: b != content[at]), label="byte")
    content[at] = new
    target.write_bytes(bytes(content))
    try:
        after = _values(LookupTables.open(d, built[0]))
    except TableError:
        return  # refused: fine
    for a, b in zip(before, after, strict=True):
        np.testing.assert_array_equal(a, b)

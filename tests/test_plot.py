"""evoseed plot: learning curves and summary of statS files (synthetic runs + evorobotpy's bundled runs)."""

import numpy as np
import pytest
from PIL import Image

from conftest import REFERENCE_DIR
from evoseed.errors import EvoseedError
from evoseed.plot import curve_band, load_run, plot_runs, step_marks, value_at_mark


def fake_stats(generations: int, seed: int) -> np.ndarray:
    """(generations, 6) rows like a run's: increasing steps on an irregular grid, rising fitness."""
    rng = np.random.default_rng(seed)
    steps = np.cumsum(rng.uniform(1.5e5, 2.5e5, generations))
    best_gen = np.maximum.accumulate(rng.uniform(20, 40, generations) + np.arange(generations))
    rows = np.column_stack([steps, best_gen + 5, best_gen, rng.uniform(10, 30, generations),
                            rng.uniform(20, 40, generations), rng.uniform(30, 50, generations)])
    return rows


@pytest.fixture
def run_dir(tmp_path):
    folder = tmp_path / "myrun"
    folder.mkdir()
    runs = {1: fake_stats(12, 1), 2: fake_stats(8, 2), 3: fake_stats(20, 3)}
    for seed, rows in runs.items():
        np.save(folder / f"statS{seed}.npy", rows.reshape(-1))
    (folder / "bestgS1.npy").write_bytes(b"not a stat file, must be ignored")
    return folder, runs


def test_plot_writes_png_and_summary_matches_arrays(run_dir):
    folder, runs = run_dir
    lines = []
    result = plot_runs(folder, out=lines.append)
    png = folder / "curves.png"
    assert result["out_file"] == str(png)
    with Image.open(png) as im:
        assert im.format == "PNG"
        width, height = im.size
        assert 1000 <= width <= 2500 and 300 <= height <= 1200
    assert [p.name for p in folder.iterdir() if p.name.startswith(".")] == []  # no temporary file left
    seeds = result["ours"]["seeds"]
    assert [s["seed"] for s in seeds] == [1, 2, 3]
    for s in seeds:
        rows = runs[s["seed"]]
        assert s["generations"] == len(rows)
        assert s["steps"] == int(rows[-1, 0])
        assert s["best_generalisation"] == rows[-1, 2]
        assert s["best_fitness"] == rows[-1, 1]
        assert s["centroid_fitness"] == rows[-1, 4]
    mean = result["ours"]["mean"]
    assert mean["best_generalisation"] == pytest.approx(np.mean([r[-1, 2] for r in runs.values()]))
    assert mean["generations"] == pytest.approx(np.mean([len(r) for r in runs.values()]))
    assert result["reference"] is None
    assert result["log_x"] is False  # 2e5 .. 1.6e6 steps: one decade, linear axis
    assert any(line.split()[:1] == ["mean"] for line in lines)
    assert lines[-1] == f"wrote {png}"
    # marks: 1e6 is reached by all three seeds; the value is the first row with steps >= 1e6
    row = next(r for r in result["marks"] if r["steps"] == 1e6)
    expected = [r[np.searchsorted(r[:, 0], 1e6), 2] for r in runs.values()]
    assert row["ours"]["mean"] == pytest.approx(np.mean(expected))
    assert row["ours"]["min"] == min(expected) and row["ours"]["max"] == max(expected)


def test_curve_band_uses_the_common_range(run_dir):
    folder, runs = run_dir
    loaded = load_run(folder)
    grid = np.linspace(max(r[0, 0] for r in runs.values()), min(r[-1, 0] for r in runs.values()), 7)
    mean, low, high = curve_band(loaded, 2, grid)
    values = np.array([np.interp(grid, r[:, 0], r[:, 2]) for r in runs.values()])
    np.testing.assert_allclose(mean, values.mean(axis=0))
    np.testing.assert_allclose(low, values.min(axis=0))
    np.testing.assert_allclose(high, values.max(axis=0))


def test_step_marks_and_value_at_mark():
    assert step_marks(2e5, 2e7) == [3e5, 1e6, 3e6, 1e7]
    rows = np.array([[10.0, 0, 1, 0, 0, 0], [20.0, 0, 2, 0, 0, 0], [30.0, 0, 3, 0, 0, 0]])
    assert value_at_mark(rows, 20.0) == 2.0  # steps >= mark, so an exact hit counts
    assert value_at_mark(rows, 21.0) == 3.0
    assert value_at_mark(rows, 31.0) is None


def test_reference_overlay_matches_evorobotpy_figures(run_dir, tmp_path):
    folder, _ = run_dir
    lines = []
    out_file = tmp_path / "with_reference.png"
    result = plot_runs(folder, out_file=out_file, reference_dir=REFERENCE_DIR, out=lines.append)
    assert out_file.is_file()
    with Image.open(out_file) as im:
        assert im.format == "PNG"
    assert result["log_x"] is True
    assert result["reference"]["label"] == "evorobotpy"
    assert len(result["reference"]["seeds"]) == 10
    marks = {r["steps"]: r for r in result["marks"]}
    # evorobotpy's published means of best generalisation (first row with steps >= the mark)
    assert marks[1e8]["reference"]["mean"] == pytest.approx(58.7, abs=0.1)
    assert marks[3e8]["reference"]["mean"] == pytest.approx(305.0, abs=0.1)
    assert marks[1e9]["reference"]["mean"] == pytest.approx(486.4, abs=0.1)
    assert marks[3e8]["ours"] is None  # the synthetic runs stop near 1.6e6 steps
    assert marks[1e6]["ours"] is not None and marks[1e6]["reference"] is not None
    # the end of our shortest seed is a comparison row too
    assert any(r.get("ours_end") and r["reference"] is not None for r in result["marks"])
    text = "\n".join(lines)
    assert "evorobotpy" in text and "300M" in text and "305.0" in text


def one_line_error(excinfo) -> str:
    message = str(excinfo.value)
    assert message and "\n" not in message
    return message


def test_empty_folder_is_a_one_line_error(tmp_path):
    with pytest.raises(EvoseedError) as excinfo:
        plot_runs(tmp_path)
    message = one_line_error(excinfo)
    assert str(tmp_path) in message and "statS" in message
    with pytest.raises(EvoseedError) as excinfo:
        plot_runs(tmp_path / "missing")
    assert "no such folder" in one_line_error(excinfo)


@pytest.mark.parametrize("content", ["seven_values", "not_npy", "decreasing_steps", "empty"])
def test_malformed_stat_file_is_a_one_line_error(tmp_path, content):
    path = tmp_path / "statS1.npy"
    if content == "seven_values":
        np.save(path, np.arange(7.0))
    elif content == "not_npy":
        path.write_bytes(b"garbage, not numpy\n" * 5)
    elif content == "decreasing_steps":
        np.save(path, np.array([[2.0, 0, 0, 0, 0, 0], [1.0, 0, 0, 0, 0, 0]]).reshape(-1))
    else:
        np.save(path, np.zeros(0))
    with pytest.raises(EvoseedError) as excinfo:
        plot_runs(tmp_path)
    assert str(path) in one_line_error(excinfo)
    assert not (tmp_path / "curves.png").exists()


def test_bad_image_suffix_is_a_one_line_error(run_dir, tmp_path):
    folder, _ = run_dir
    with pytest.raises(EvoseedError) as excinfo:
        plot_runs(folder, out_file=tmp_path / "curves.txt")
    assert ".png" in one_line_error(excinfo)


def test_reference_of_another_task_is_refused(run_dir, tmp_path):
    """The bundled reference is evorobotpy's double pole: a CartPole folder may not be overlaid on it."""
    folder, _ = run_dir
    (folder / "CartPole-v1.ini").write_text("[ADAPT]\nenvironment = CartPole-v1\n")
    with pytest.raises(EvoseedError) as excinfo:
        plot_runs(folder, out_file=tmp_path / "x.png", reference_dir=REFERENCE_DIR, out=lambda line: None)
    message = one_line_error(excinfo)
    assert "runs of ErDpole" in message and "runs of CartPole-v1" in message
    assert not (tmp_path / "x.png").exists()
    (folder / "CartPole-v1.ini").write_text("[ADAPT]\nenvironment = ErDpole\n")  # the same task: overlaid
    lines = []
    plot_runs(folder, out_file=tmp_path / "y.png", reference_dir=REFERENCE_DIR, out=lines.append)
    assert (tmp_path / "y.png").is_file() and not any(line.startswith("note:") for line in lines)


def test_bundled_reference_is_the_task_at_hand(run_dir, tmp_path):
    """``--reference`` alone picks evorobotpy's bundled runs of the run folder's own task."""
    from evoseed.published import published_dir

    assert published_dir("HopperBulletEnv-v0").name == "xhopper"
    assert published_dir("ErDpole") == published_dir(None)
    with pytest.raises(EvoseedError) as excinfo:
        published_dir("CartPole-v1")
    assert "evorobotpy published no runs of CartPole-v1" in one_line_error(excinfo)
    folder, _ = run_dir
    (folder / "hopper.ini").write_text("[ADAPT]\nenvironment = HopperBulletEnv-v0\n")
    result = plot_runs(folder, out_file=tmp_path / "h.png", reference_dir=published_dir("HopperBulletEnv-v0"),
                       out=lambda line: None)
    assert len(result["reference"]["seeds"]) == 10


def test_several_folders_drawn_side_by_side_with_one_column_each(run_dir, tmp_path):
    """``evoseed plot -d A B C --reference``: B and C are summarised and compared at the step marks
    beside A, each value the mean (min..max) over that folder's seeds at the first row past the mark."""
    folder, runs = run_dir
    other = tmp_path / "other"
    other.mkdir()
    other_runs = {4: fake_stats(15, 4), 5: fake_stats(9, 5)}
    for seed, rows in other_runs.items():
        np.save(other / f"statS{seed}.npy", rows.reshape(-1))
    lines = []
    out_file = tmp_path / "three.png"
    result = plot_runs(folder, out_file=out_file, reference_dir=REFERENCE_DIR, other_dirs=[other], out=lines.append)
    assert out_file.is_file()
    assert [s["label"] for s in result["others"]] == ["other"]
    assert [s["seed"] for s in result["others"][0]["seeds"]] == [4, 5]
    row = next(r for r in result["marks"] if r["steps"] == 1e6)
    expected = [value_at_mark(rows, 1e6) for rows in other_runs.values()]
    assert row["others"][0] == {"mean": pytest.approx(np.mean(expected)), "min": min(expected), "max": max(expected)}
    assert row["reference"]["mean"] == pytest.approx(35.2, abs=0.1)  # evorobotpy's, as with one folder
    header = next(line for line in lines if line.strip().startswith("steps"))
    assert header.split() == ["steps", "myrun", "other", "evorobotpy"]
    (other / "CartPole-v1.ini").write_text("[ADAPT]\nenvironment = CartPole-v1\n")
    (folder / "ErDpole.ini").write_text("[ADAPT]\nenvironment = ErDpole\n")
    with pytest.raises(EvoseedError) as excinfo:
        plot_runs(folder, out_file=tmp_path / "bad.png", other_dirs=[other], out=lambda line: None)
    assert "-d " in one_line_error(excinfo)

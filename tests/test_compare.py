"""`rce-bench compare`: two result folders' cells side by side, with the one-std criterion."""

from bench.cli import main
from bench.report.compare import compare
from tests.test_tables import write_run


def folders(tmp_path):
    a, b = tmp_path / "fp32", tmp_path / "bf16"
    for seed, recon in enumerate((10.0, 12.0, 14.0)):        # mean 12, std 2
        write_run(a, "rce", 0, seed, (recon, 20.0, 100.0 + seed, 1.0), precision="fp32")
    for seed, recon in enumerate((13.5, 13.9)):              # mean 13.7: within 2 of 12
        write_run(b, "rce", 0, seed, (recon, 25.0, 101.0, 0.0), precision="bf16")
    write_run(b, "e2c", 0, 0, (1.0, 1.0, 1.0, 1.0), precision="bf16")   # only in B: not compared
    return a, b


def test_cells_side_by_side_with_the_one_std_criterion(tmp_path):
    a, b = folders(tmp_path)
    text = compare(a, b)
    assert f"A: {a} (fp32); B: {b} (bf16)" in text
    (row,) = [ln for ln in text.splitlines() if ln.startswith("| planar | 0 | RCE")]
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[3] == "3 / 2"
    assert cells[4] == "12 ± 2 -> 13.7"                    # within one std
    assert cells[5] == "20 ± 0 -> 25 *"                    # std 0: any difference is outside
    assert cells[6] == "101 ± 1 -> 101"
    assert cells[7] == "100 ± 0 -> 0 *"                    # success in %
    assert "E2C" not in text
    assert text.endswith("2 of 4 cells of B within one A standard deviation")


def test_a_cell_with_one_seed_in_a_has_no_std_to_be_outside_of(tmp_path):
    a, b = folders(tmp_path)
    write_run(a, "e2c", 0, 0, (2.0, 2.0, 2.0, 0.0), precision="fp32")
    text = compare(a, b)
    (row,) = [ln for ln in text.splitlines() if ln.startswith("| planar | 0 | E2C")]
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[3] == "1 / 1" and cells[4] == "2 (1 seed) -> 1" and "*" not in row
    assert text.endswith("2 of 4 cells of B within one A standard deviation; 4 cell(s) with one "
                         "A seed, so no A std to compare with")


def test_compare_command_and_its_bad_input(tmp_path, capsys):
    a, b = folders(tmp_path)
    assert main(["compare", str(a), str(b), "env=planar"]) == 0
    assert "| planar | 0 | RCE | 3 / 2 |" in capsys.readouterr().out
    assert main(["compare", str(a)]) == 2
    assert main(["compare", str(a), str(tmp_path / "nothing")]) == 2
    assert "holds no runs/ folder" in capsys.readouterr().err
    assert main(["compare", str(a), str(b), "env=arm"]) == 2
    assert "no finished runs of the same env" in capsys.readouterr().err

"""benchmark.figure (the README's picture): its bad input."""


def test_one_method_is_refused_in_one_line(tmp_path, capsys):
    """Issue 46, item 11: its help says two or more methods; one drew a single panel."""
    from benchmark.figure import main

    out = tmp_path / "fig.png"
    assert main(["--data", str(tmp_path), "--scene", "box", "--frame", "0001", "--methods", "joint[config=pnp,sigma_scale=1]",
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--methods needs two or more method specs, got 1" in err[0], err
    assert not out.exists()

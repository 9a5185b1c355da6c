"""``dream2real perceive`` end to end on a small scan."""

from __future__ import annotations

from dream2real.cli import main


def test_perceive_prints_a_table_and_writes_outputs(shop_scan, shop_model, capsys):
    assert main(["perceive", str(shop_scan), "--labels", "basic"]) == 0
    out = capsys.readouterr().out
    assert "reused cached scene model" in out and "objects.json" in out
    for o in shop_model.objects:
        assert o.name in out
    assert (shop_scan / "scene_model" / "overview.png").is_file()


def test_perceive_bad_input_is_a_one_line_error(tmp_path, capsys):
    assert main(["perceive", str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "does not exist" in err[0]
    assert main(["perceive", str(tmp_path), "--segmenter", "magic"]) == 2
    assert "geometric" in capsys.readouterr().err

"""`hom hand check`: the self-test passes on a sound hand and fails on a broken one."""

from __future__ import annotations

from pathlib import Path

import pytest

from hom.cli import main
from hom.hands.check import check_hand
from hom.hands.search import load_hand


def _names(report):
    return [i.name for i in report.items]


def test_check_passes_on_custom_a(monkeypatch):
    import gc
    import weakref

    from hom.hands import check as check_module

    plants = []
    build = check_module.build_scene

    def spy(*args, **kwargs):
        info = build(*args, **kwargs)
        plants.append(weakref.ref(info.plant))
        return info

    monkeypatch.setattr(check_module, "build_scene", spy)
    report = check_hand(load_hand("custom_a"), move_s=0.15)
    gc.collect()
    assert len(plants) == 1 and plants[0]() is None  # its diagram went (it lived for good)
    assert report.ok, report.text()
    names = _names(report)
    assert names[:3] == ["loads", "masses and inertias", "size"]
    assert "no contact forces at rest (q = 0)" in names
    assert "no contact forces at rest (healthy pose)" in names
    assert [n for n in names if n.startswith("finger")] == [
        f"finger {f} moves without contact" for f in ("thumb", "index", "middle")]
    mass = next(i for i in report.items if i.name == "masses and inertias").detail
    assert mass.startswith("total 62")  # custom A weighs 0.62 kg (docs/hands.md)
    text = report.text()
    assert text.count("[  ok]") == len(report.items) and "all checks passed" in text


def test_check_fails_when_a_finger_cannot_move(tmp_path: Path):
    # An effort limit of 0.1 mN*m cannot lift a finger against gravity, let alone move it.
    src = Path(load_hand("custom_a").path).read_text()
    cfg = tmp_path / "weak.yaml"
    assert "effort_limit" not in src  # the default, 2 N*m
    cfg.write_text("effort_limit: 0.0001\n" + src)
    weak = load_hand(str(cfg))
    assert weak.effort_limit == pytest.approx(1e-4)
    report = check_hand(weak, move_s=0.15)
    assert not report.ok
    failed = [i for i in report.items if not i.ok]
    assert failed and all(i.name.startswith("finger") for i in failed)
    assert "FAILED" in report.text()


@pytest.mark.parametrize("hand", ["custom_b", "orca_v2", "wuji"])
@pytest.mark.slow
def test_check_passes_on_project_hands(hand, hands_dir):
    report = check_hand(load_hand(hand))
    assert report.ok, report.text()


def test_cli_check_exit_codes(tmp_path, capsys):
    assert main(["hand", "check", "no_such_hand"]) == 2
    assert "unknown hand" in capsys.readouterr().err

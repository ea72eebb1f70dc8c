import sys
import textwrap

import pytest

from exoplore.registry import Registry, build


def make_registry():
    reg = Registry("reward")

    @reg.register("gait")
    class Gait:
        def __init__(self, scale=1.0):
            self.scale = scale

    @reg.register("arm")
    def arm(scale=2.0):
        return ("arm", scale)

    return reg, Gait


def test_register_get_and_names():
    reg, Gait = make_registry()
    assert reg.get("gait") is Gait
    assert reg.names() == ["arm", "gait"]
    assert "gait" in reg and len(reg) == 2


def test_duplicate_name_is_refused():
    reg, _ = make_registry()
    with pytest.raises(KeyError, match="reward 'gait' is already registered"):
        reg.register("gait")(object)


def test_unknown_name_lists_registered():
    reg, _ = make_registry()
    with pytest.raises(KeyError, match=r"unknown reward 'foo'; registered: arm, gait"):
        reg.get("foo")


def test_build_by_name_and_kwargs():
    reg, Gait = make_registry()
    obj = build(reg, {"name": "gait", "scale": 3.0})
    assert isinstance(obj, Gait) and obj.scale == 3.0
    assert build(reg, "arm") == ("arm", 2.0)
    with pytest.raises(KeyError, match="needs 'name'"):
        build(reg, {"scale": 1.0})


def test_plugin_by_target_outside_the_package(tmp_path, monkeypatch):
    (tmp_path / "my_ext.py").write_text(
        textwrap.dedent("""
        class Doubler:
            def __init__(self, factor, offset=0.0):
                self.factor, self.offset = factor, offset
            def __call__(self, x):
                return self.factor * x + self.offset
    """)
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    reg, _ = make_registry()
    obj = build(reg, {"_target_": "my_ext.Doubler", "factor": 2.0}, offset=1.0)
    assert obj(3.0) == 7.0
    sys.modules.pop("my_ext", None)

"""Parameters and scenarios: the CLI's validation and its words."""

import math

import pytest

import evsc
from conftest import cli


def test_defaults_builtin_sets_and_round_trip(tmp_path):
    p = evsc.Params()
    assert p["vehicle.mass"] == 1650.0 and "vehicle.mass" in p and "vehicle.mas" not in p
    assert len(p.keys()) > 100 and all(k in p for k in p.keys())
    paper = evsc.Params("paper")
    assert paper != p and evsc.Params("realistic")["sensors.enabled"] is True
    # Saved and read back exactly, as the CLI's --params reads it.
    p["vehicle.mass"] = 1234.5678901234567
    path = tmp_path / "p.toml"
    p.save(path)
    assert evsc.Params(path) == p and evsc.Params(str(path))["vehicle.mass"] == 1234.5678901234567
    assert evsc.Params.from_toml(p.to_toml()) == p
    assert not list(tmp_path.glob(".*")), "no temporary file left behind"
    q = p.replace({"vehicle.mass": 1500, "road.mu": 0.5})
    assert (q["vehicle.mass"], q["road.mu"], p["vehicle.mass"]) == (1500.0, 0.5, 1234.5678901234567)
    d = q.to_dict()
    assert d["vehicle.mass"] == 1500.0 and set(d) == set(q.keys())


@pytest.mark.parametrize(
    "key, value, words",
    [
        ("vehicle.mas", 1, "unknown field `mas`"),
        ("vehicl.mass", 1, "unknown field `vehicl`"),
        ("vehicle.mass", "heavy", 'vehicle.mass: invalid type: string "heavy", expected a number'),
        ("vehicle.mass", -5.0, "vehicle.mass = -5 is outside the allowed range"),
        ("vehicle.mass", math.nan, "vehicle.mass"),
    ],
)
def test_bad_keys_and_values_are_refused_in_the_cli_words(key, value, words, evsc_bin, tmp_path):
    p = evsc.Params()
    with pytest.raises(evsc.EvscError) as e:
        p[key] = value
    assert words in str(e.value) and str(e.value).startswith("parameter overrides: ")
    assert p == evsc.Params(), "a refused edit changes nothing"
    # The same key in a file: the package and the CLI say the same.
    section, name = key.split(".")
    text = f"[{section}]\n{name} = {value!r}\n".replace("'", '"')
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(evsc.EvscError) as e:
        evsc.Params(f)
    code, _, err = cli(evsc_bin, "params", "show", "--params", f)
    assert code == 2 and err.strip() == f"error: {e.value}"


def test_a_whole_section_is_not_a_value():
    p = evsc.Params()
    with pytest.raises(evsc.EvscError, match="vehicle is a section; set its keys one by one"):
        p["vehicle"] = {"mass": 1500}
    with pytest.raises(evsc.EvscError, match="is a section"):
        p.replace({"vehicle": {"mass": 1500}})
    assert p == evsc.Params()


def test_wrong_types_and_missing_files(tmp_path):
    with pytest.raises(TypeError):
        evsc.Params()["vehicle.mass"] = object()
    with pytest.raises(KeyError, match="vehicle.mas"):
        evsc.Params()["vehicle.mas"]
    with pytest.raises(evsc.EvscError, match="cannot read"):
        evsc.Params(tmp_path / "missing.toml")
    with pytest.raises(evsc.EvscError, match="unknown scenario|nowhere"):
        evsc.Scenario("nowhere")
    with pytest.raises(TypeError):
        evsc.simulate(3)


def test_scenarios():
    assert "dlc-decel" in evsc.scenarios()
    s = evsc.Scenario("dlc-decel")
    assert s.name == "dlc-decel" and s.speed == 83.0 and s.duration > 5
    back = evsc.Scenario.from_toml(s.to_toml())
    assert back.to_toml() == s.to_toml()

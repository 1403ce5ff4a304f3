"""Tests of the vehicle file format and auvsym.model.vehicles.load_vehicle (accepted, refused
files)."""

from __future__ import annotations

import copy
from importlib import resources

import numpy as np
import pytest
import yaml

from auvsym.errors import AuvsymError, ConfigError, ModelError
from auvsym.model.vehicles import list_builtin_vehicles, load_vehicle, vehicle_from_mapping

pytestmark = pytest.mark.unit

BUILTIN = resources.files("auvsym.model.vehicles") / "data" / "nps_auv.yaml"
BASE = yaml.safe_load(BUILTIN.read_text(encoding="utf-8"))


def _term_index(data, name):
    return next(i for i, t in enumerate(data["hull_terms"]["terms"]) if t["name"] == name)


def _am_index(data, name):
    return next(i for i, t in enumerate(data["added_mass"]["derivatives"]) if t["name"] == name)


def _write(tmp_path, data, name="vehicle.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


# ------------------------------------------------------------------------------ the built-in
def test_builtin_listed_and_loaded_by_name_or_path():
    assert "nps_auv" in list_builtin_vehicles()
    by_name = load_vehicle("nps_auv")
    with resources.as_file(BUILTIN) as path:
        by_path = load_vehicle(path)
        by_str = load_vehicle(str(path))
    np.testing.assert_array_equal(by_name.M, by_path.M)
    np.testing.assert_array_equal(by_name.M, by_str.M)
    assert by_name.name == "nps_auv"


def test_round_trip_through_safe_dump(tmp_path):
    veh = load_vehicle(_write(tmp_path, copy.deepcopy(BASE)))
    np.testing.assert_array_equal(veh.M, load_vehicle("nps_auv").M)


def test_description_says_which_vehicle_it_is():
    d = load_vehicle("nps_auv").description
    for fact in (
        "Swimmer Delivery Vehicle",
        "Smith, Crane & Summey 1978",
        "Healey & Lienard 1993",
        "5.3 m, 5.4 t",
        "not the 2.2 m NPS AUV II",
        "Healey & Good 1992",
        "fins are at zero",
        "propeller is stopped",
        "tau alone",
    ):
        assert fact in d, fact


def test_every_number_has_unit_and_known_source():
    keys = {s["key"] for s in BASE["sources"]}
    for name, entry in BASE["constants"].items():
        assert entry["unit"], name
        assert entry["source"] in keys, name
    for section in ("added_mass", "hull_terms", "crossflow", "restoring"):
        assert BASE[section]["source"] in keys, section
    assert BASE["added_mass"]["unit"] == "1" and BASE["hull_terms"]["unit"] == "1"


def test_table_of_nps_auv_md_is_complete():
    veh = load_vehicle("nps_auv")
    per_row = {row: sum(t.row == row for t in veh.hull_terms) for row in "XYZKMN"}
    assert per_row == {"X": 10, "Y": 9, "Z": 10, "K": 10, "M": 10, "N": 9}
    negative = {t.name for t in veh.hull_terms if t.sign == -1}
    assert negative == {"Cd0", "Zwn", "Zqn", "Kpn", "Mwn", "Mqn"}
    assert len(veh.added_mass_terms) == 14


def test_numeric_strings_are_numbers(tmp_path):
    # YAML 1.1 reads 1e-4 (no dot) as a string; the loader accepts it as a number
    data = copy.deepcopy(BASE)
    data["constants"]["eps_cf"]["value"] = "1e-4"
    assert load_vehicle(_write(tmp_path, data)).eps_cf == 1e-4


def test_extra_constants_are_kept(tmp_path):
    data = copy.deepcopy(BASE)
    data["constants"]["U0"] = {"value": 1.5, "unit": "m/s", "source": "auvsym"}
    assert load_vehicle(_write(tmp_path, data)).constants["U0"] == 1.5


# ------------------------------------------------------------------------------ refused files
def _set(*keys_value):
    *keys, value = keys_value

    def mutate(d):
        node = d
        for k in keys[:-1]:
            node = node[k]
        node[keys[-1]] = value

    return mutate


def _del(*keys):
    def mutate(d):
        node = d
        for k in keys[:-1]:
            node = node[k]
        del node[keys[-1]]

    return mutate


def _rename(*keys_new):
    *keys, new = keys_new

    def mutate(d):
        node = d
        for k in keys[:-1]:
            node = node[k]
        node[new] = node.pop(keys[-1])

    return mutate


T0 = 0  # first hull term: Xvv, [v, v], power 2
CD0 = _term_index(BASE, "Cd0")
NVDOT = _am_index(BASE, "Nvdot")
XUDOT = _am_index(BASE, "Xudot")

REFUSED = {
    "unknown velocity": (
        _set("hull_terms", "terms", T0, "factors", ["v", "x"]),
        ConfigError,
        ["hull_terms.terms[0].factors[1]", "unknown velocity `x`", "u, v, w, p, q, r"],
    ),
    "unknown velocity in abs": (
        _set("hull_terms", "terms", CD0, "factors", ["u", "abs(uu)"]),
        ConfigError,
        [f"hull_terms.terms[{CD0}].factors[1]", "`uu`", "did you mean `u`?"],
    ),
    "unknown added-mass column": (
        _set("added_mass", "derivatives", XUDOT, "column", "x"),
        ConfigError,
        [f"added_mass.derivatives[{XUDOT}].column", "unknown velocity `x`"],
    ),
    "missing constant": (
        _del("constants", "rho"),
        ConfigError,
        ["constants: missing constant `rho`", "kg/m^3"],
    ),
    "missing constant, typo suggested": (
        _rename("constants", "Cdy", "Cyd"),
        ConfigError,
        ["constants: missing constant `Cdy`", "did you mean `Cyd`?"],
    ),
    "missing constant of a hull term": (
        _del("constants", "Cd0"),
        ConfigError,
        [f"hull_terms.terms[{CD0}].constant", "missing constant `Cd0`"],
    ),
    "unknown key in a constant": (
        _rename("constants", "L", "unit", "units"),
        ConfigError,
        [
            "constants.L: unknown key `units`; did you mean `unit`?",
            "constants.L: missing required key `unit`",
        ],
    ),
    "unknown top-level key": (
        _rename("hull_terms", "hul_terms"),
        ConfigError,
        ["unknown key `hul_terms`; did you mean `hull_terms`?"],
    ),
    "unknown key in a hull term": (
        _rename("hull_terms", "terms", T0, "factors", "factor"),
        ConfigError,
        ["hull_terms.terms[0]: unknown key `factor`; did you mean `factors`?"],
    ),
    "wrong type, value": (
        _set("constants", "L", "value", "five"),
        ConfigError,
        ["constants.L.value", "expected a number", "'five'"],
    ),
    "wrong type, bool": (
        _set("hull_terms", "terms", T0, "value", True),
        ConfigError,
        ["hull_terms.terms[0].value", "expected a number"],
    ),
    "wrong type, factors": (
        _set("hull_terms", "terms", T0, "factors", "v v"),
        ConfigError,
        ["hull_terms.terms[0].factors", "list"],
    ),
    "wrong type, section": (
        _set("constants", [1, 2, 3]),
        ConfigError,
        ["constants", "dictionary"],
    ),
    "wrong unit": (
        _set("constants", "L", "unit", "ft"),
        ConfigError,
        ["constants.L.unit: expected `m`; received `ft`"],
    ),
    "vector expected": (
        _set("constants", "r_g", "value", 0.061),
        ConfigError,
        ["constants.r_g.value", "list of 3 numbers"],
    ),
    "scalar expected": (
        _set("constants", "W", "value", [1.0, 2.0, 3.0]),
        ConfigError,
        ["constants.W.value", "expected a number"],
    ),
    "non-positive constant": (
        _set("constants", "rho", "value", -1025.0),
        ConfigError,
        ["constants.rho.value", "positive"],
    ),
    "bad station count": (
        _set("constants", "n_stations", "value", 10.5),
        ConfigError,
        ["constants.n_stations.value", "integer >= 2"],
    ),
    "unknown row": (
        _set("hull_terms", "terms", T0, "row", "Q"),
        ConfigError,
        ["hull_terms.terms[0].row", "unknown row `Q`", "X, Y, Z, K, M, N"],
    ),
    "inconsistent power": (
        _set("hull_terms", "terms", T0, "power", 3),
        ConfigError,
        ["hull_terms.terms[0].power", "not a force", "expected power 2"],
    ),
    "not quadratic": (
        _set("hull_terms", "terms", T0, "factors", ["v", "v", "v"]),
        ConfigError,
        ["hull_terms.terms[0].factors", "product of 2 velocities"],
    ),
    "bad sign": (
        _set("hull_terms", "terms", T0, "sign", 2),
        ConfigError,
        ["hull_terms.terms[0].sign", "+1 or -1"],
    ),
    "value and constant": (
        _set("hull_terms", "terms", CD0, "value", 0.1),
        ConfigError,
        [f"hull_terms.terms[{CD0}]", "exactly one of `value` and `constant`"],
    ),
    "duplicate term": (
        lambda d: d["hull_terms"]["terms"].append(copy.deepcopy(d["hull_terms"]["terms"][0])),
        ConfigError,
        ["is already given at hull_terms.terms[0]", "`Xvv`"],
    ),
    "unknown source": (
        _set("constants", "L", "source", "smith1987"),
        ConfigError,
        ["constants.L.source", "unknown source `smith1987`", "did you mean `smith1978`?"],
    ),
    "added-mass name mismatch": (
        _set("added_mass", "derivatives", XUDOT, "name", "Xvdot"),
        ConfigError,
        [f"added_mass.derivatives[{XUDOT}].name", "expected `Xudot`"],
    ),
    "unknown model form": (
        _set("model_form", "matrices"),
        ConfigError,
        ["model_form", "unknown model form `matrices`", "expected one of derivatives"],
    ),
    "missing model form": (
        _del("model_form"),
        ConfigError,
        ["(top level): missing required key `model_form`", "derivatives"],
    ),
    "bad strip range": (
        _set("crossflow", "x_range", [0.5, -0.5]),
        ConfigError,
        ["crossflow.x_range", "x_min < x_max"],
    ),
    "non-symmetric M": (
        _set("added_mass", "derivatives", NVDOT, "value", 1.0e-2),
        ModelError,
        ["added_mass", "not symmetric", "`Yrdot`", "`Nvdot`"],
    ),
    "M not positive definite (added mass)": (
        _set("added_mass", "derivatives", XUDOT, "value", 0.1),
        ModelError,
        ["not positive definite", "eigenvalues", "added_mass", "constants.inertia"],
    ),
    "M not positive definite (inertia)": (
        _set("constants", "Ix", "value", -5000.0),
        ModelError,
        ["not positive definite", "eigenvalues", "constants.inertia"],
    ),
}


@pytest.mark.parametrize("case", list(REFUSED), ids=list(REFUSED))
def test_refused_file(tmp_path, case):
    mutate, error, fragments = REFUSED[case]
    data = copy.deepcopy(BASE)
    mutate(data)
    path = _write(tmp_path, data)
    with pytest.raises(error) as info:
        load_vehicle(path)
    message = str(info.value)
    assert "\n" not in message, message
    assert message.startswith(str(path)), message
    for fragment in fragments:
        assert fragment in message, f"{fragment!r} not in {message!r}"


def test_eigenvalues_in_message(tmp_path):
    data = copy.deepcopy(BASE)
    data["added_mass"]["derivatives"][XUDOT]["value"] = 0.1
    with pytest.raises(ModelError) as info:
        load_vehicle(_write(tmp_path, data))
    # M[0,0] = m + r3 * (-0.1): the negative eigenvalue is printed
    assert "eigenvalues [-2188.64, 4154.68," in str(info.value), str(info.value)


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("model_form: derivatives\nname: [unclosed\n", "invalid YAML at line"),
        ("- a\n- b\n", "expected a mapping"),
        ("", "expected a mapping"),
        ("!!python/object/apply:os.system ['echo unsafe']\n", "invalid YAML"),
    ],
)
def test_refused_text(tmp_path, text, fragment):
    path = tmp_path / "bad.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        load_vehicle(path)
    assert fragment in str(info.value)
    assert str(path) in str(info.value)


def test_unknown_builtin_name_suggests():
    with pytest.raises(ConfigError) as info:
        load_vehicle("nps_au")
    assert "not a built-in vehicle (bluerov2_heavy, nps_auv)" in str(info.value)
    assert "did you mean `nps_auv`?" in str(info.value)


def test_mapping_api_and_prefix():
    data = copy.deepcopy(BASE)
    del data["constants"]["g"]
    with pytest.raises(ConfigError, match=r"^config\.vehicle: constants: missing constant `g`"):
        vehicle_from_mapping(data, where="config.vehicle")
    with pytest.raises(ConfigError, match="expected a mapping"):
        vehicle_from_mapping([1, 2], where="config.vehicle")


def test_errors_are_exit_worthy():
    for cls in (ConfigError, ModelError):
        assert issubclass(cls, AuvsymError)
        assert isinstance(cls.exit_code, int) and cls.exit_code != 0

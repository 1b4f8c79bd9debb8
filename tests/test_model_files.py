"""Model and experiment files: good ones load, bad ones name the file and the field."""

import re

import pytest

import jaxbrach as jb
from jaxbrach.experiments import load_free_swing

GOOD = """
name = "three_link_test"
gravity = 9.81

[sensors]
grasp_link = "LA"
trunk_link = "TK"
shoulder_link = "RA"

[[links]]
name = "RA"
length = 0.58
mass = 0.70
com = 0.5
radius = 0.03
actuated = false

[[links]]
name = "TK"
parent = "RA"
attach = 1.0
length = 0.55
mass = 5.0
com = 0.5
radius = 0.08
actuated = true
torque_limit = 40.0

[[links]]
name = "LA"
parent = "TK"
attach = 0.0
length = 0.58
mass = 0.70
com = 0.5
radius = 0.03
actuated = true
torque_limit = 30.0
"""


def write(tmp_path, text, name="m.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_shipped_models_load_with_thesis_structure():
    three = jb.load_model("three_link")
    assert three.names == ("RA", "TK", "LA") and three.actuated == (False, True, True)
    nine = jb.load_model("nine_link")
    assert nine.names == ("RLA", "RUA", "TRK", "LUA", "LLA", "RUL", "RLL", "LUL", "LLL")
    assert nine.actuated == (False,) + (True,) * 8
    assert [nine.names[p] if p >= 0 else None for p in nine.parents] == [
        None, "RLA", "RUA", "TRK", "LUA", "TRK", "RUL", "TRK", "LUL"]
    for m in (three, nine):
        assert 5.5 < float(m.total_mass) < 7.5  # a lar gibbon


@pytest.mark.parametrize("old,new,field,expected", [
    ('mass = 5.0', 'mass = -5.0', r"links\[1\]\.mass", "positive number"),
    ('mass = 5.0', 'mass = "heavy"', r"links\[1\]\.mass", "finite number"),
    ('length = 0.55', '', r"links\[1\]\.length", "present"),
    ('parent = "TK"', 'parent = "XX"', r"links\[2\]\.parent", "name of another link"),
    ('parent = "RA"', 'parent = "LA"', r"links\[\d\]\.parent", "without cycles"),
    ('name = "LA"', 'name = "TK"', r"links\[2\]\.name", "not used by another"),
    ('radius = 0.08', 'radius = 0.08\ninertia = 0.1', r"links\[1\]\.inertia", "exactly one"),
    ('actuated = true', 'actuated = "yes"', r"links\[1\]\.actuated", "true or false"),
    ('grasp_link = "LA"', 'grasp_link = "HAND"', r"sensors\.grasp_link", "a link name"),
    ('gravity = 9.81', 'gravity = 9.81\nmagic = 1', r"magic", "known fields"),
])
def test_bad_model_file_names_file_and_field(tmp_path, old, new, field, expected):
    assert old in GOOD
    p = write(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(jb.ConfigError, match=re.escape(str(p)) + ": " + field + ".*" + expected):
        jb.load_model(p)


def test_two_roots_rejected(tmp_path):
    text = GOOD.replace('parent = "RA"\nattach = 1.0\n', "", 1)
    p = write(tmp_path, text)
    with pytest.raises(jb.ConfigError, match=r"links: expected exactly one root"):
        jb.load_model(p)


def test_toml_syntax_error_names_file(tmp_path):
    p = write(tmp_path, GOOD + "\n[[links]\n")
    with pytest.raises(jb.ConfigError, match=re.escape(str(p)) + ": <syntax>"):
        jb.load_model(p)


def test_unknown_model_name():
    with pytest.raises(jb.ConfigError, match="one of .*nine_link"):
        jb.load_model("eleven_link")


EXP = """
[experiment]
kind = "free_swing"
model = "three_link"
duration_s = 1.2
dtype = "float64"

[initial]
pose_deg = [-35.0, 35.0, -145.0]

[scene]
target_bar = [0.65, 0.0]
grasp_radius = 0.04
alert_radius = 0.25
"""


@pytest.mark.parametrize("old,new,field", [
    ('model = "three_link"', 'model = "no_such_model"', r"experiment\.model"),
    ("duration_s = 1.2", "duration_s = -1.0", r"experiment\.duration_s"),
    ('dtype = "float64"', 'dtype = "float16"', r"experiment\.dtype"),
    ("grasp_radius = 0.04", "grasp_radius = 0.5", r"scene\.alert_radius"),
    ("[initial]", "[initial]\nvelocity_deg_s = [1.0]", r"initial\.velocity_deg_s"),
    ("target_bar = [", "rear_bar = [5.0, 5.0]\ntarget_bar = [", r"scene\.rear_bar"),
])
def test_bad_experiment_file_names_field(tmp_path, old, new, field):
    assert old in EXP
    p = write(tmp_path, EXP.replace(old, new, 1), "e.toml")
    with pytest.raises(jb.ConfigError, match=re.escape(str(p)) + ": " + field):
        load_free_swing(p)

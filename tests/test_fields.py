"""ledsim.io.fields.Table: the typed reader of the rig and dataset configs."""
import pytest

from ledsim.errors import LedsimError
from ledsim.io.fields import Table


def test_reads_typed_values_and_defaults():
    t = Table({"n": 3, "x": 2, "s": "a", "p": [1, 2.5, -3]}, "[cam]", {"n", "x", "s", "p", "absent"})
    assert t.integer("n", 0, 1) == 3 and t.integer("absent", 7) == 7
    assert t.number("x", 1.0, positive=True) == 2.0 and isinstance(t.number("x", 1.0), float)
    assert t.string("s") == "a" and t.string("absent") is None
    assert t.vec3("p", [0, 0, 0]) == (1.0, 2.5, -3.0)


@pytest.mark.parametrize("data,read,message", [
    ({"zoom": 2}, lambda t: None, "[cam]: unknown key(s) zoom (allowed: n, p, s, x)"),
    ({"n": 0}, lambda t: t.integer("n", 1, 1), "[cam].n must be at least 1, got 0"),
    ({"n": 1.5}, lambda t: t.integer("n", 1), "[cam].n must be a whole number, got 1.5"),
    ({"n": True}, lambda t: t.integer("n", 1), "[cam].n must be a whole number, got True"),
    ({"x": -1}, lambda t: t.number("x", 1.0, positive=True), "[cam].x must be a positive number, got -1"),
    ({"x": -0.5}, lambda t: t.number("x", 1.0, minimum=0), "[cam].x must be a number >= 0, got -0.5"),
    ({"x": float("inf")}, lambda t: t.number("x", 1.0), "[cam].x must be a number, got inf"),
    ({"s": 3}, lambda t: t.string("s", what="a file name"), "[cam].s must be a file name, got 3"),
    ({"p": [1, 2]}, lambda t: t.vec3("p", [0, 0, 0]), "[cam].p must be a list of 3 numbers (metres), got [1, 2]"),
    ({"p": [1, float("nan"), 0]}, lambda t: t.vec3("p", [0, 0, 0]),
     "[cam].p must be 3 finite numbers within +-1000 m, got [1, nan, 0]"),
    ({"p": [0, 0, 21]}, lambda t: t.vec3("p", [0, 0, 0], limit_m=20),
     "[cam].p must be 3 finite numbers within +-20 m, got [0, 0, 21]"),
    ({"x": 101}, lambda t: t.number("x", 1.0, minimum=0.1, maximum=100), "[cam].x must be a number from 0.1 to 100, got 101"),
    ({"x": 0}, lambda t: t.number("x", 1.0, positive=True, maximum=5), "[cam].x must be a positive number <= 5, got 0"),
])
def test_each_problem_is_one_line_naming_the_key(data, read, message):
    with pytest.raises(LedsimError) as exc:
        read(Table(data, "[cam]", {"n", "x", "s", "p"}))
    assert str(exc.value) == message


def test_top_level_names_keys_bare_and_refuses_non_tables():
    with pytest.raises(LedsimError, match=r"^spp must be at least 1, got 0$"):
        Table({"spp": 0}, "", {"spp"}).integer("spp", 32, 1)
    with pytest.raises(LedsimError, match=r"^unknown key\(s\) frame_per_map \(allowed: frames_per_map\)$"):
        Table({"frame_per_map": 3}, "", {"frames_per_map"})
    with pytest.raises(LedsimError, match=r"^\[lamps.x\] must be a table$"):
        Table(5, "[lamps.x]", set())


def test_dataclass_tables_type_each_key_by_its_default():
    import dataclasses

    from ledsim.io.fields import read_dataclass

    @dataclasses.dataclass(frozen=True)
    class Lens:
        on: bool = False
        bits: int = 12
        f: float = 1.8
        kind: str = "a"

    assert read_dataclass(Lens, None, "[lens]") == Lens()
    got = read_dataclass(Lens, {"f": 2, "bits": 10}, "[lens]", ranges={"f": (1.0, None)})
    assert got == Lens(bits=10, f=2.0) and isinstance(got.f, float)
    for data, message in (({"on": 1}, "[lens].on must be a bool, got 1"),
                          ({"bits": 12.5}, "[lens].bits must be a whole number, got 12.5"),
                          ({"f": "x"}, "[lens].f must be a finite float, got 'x'"),
                          ({"f": 0.5}, "[lens].f must be >= 1, got 0.5"),
                          ({"f": float("inf")}, "[lens].f must be a finite float, got inf"),
                          ({"bits": 17}, "[lens].bits must be from 1 to 16, got 17"),
                          ({"kind": "c"}, "[lens].kind must be one of a, b, got 'c'"),
                          ({"zoom": 2}, "[lens]: unknown key(s) zoom (allowed: bits, f, kind, on)")):
        with pytest.raises(LedsimError) as exc:
            read_dataclass(Lens, data, "[lens]", choices={"kind": ("a", "b")}, ranges={"f": (1.0, None), "bits": (1, 16)})
        assert str(exc.value) == message

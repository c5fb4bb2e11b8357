import pytest

from common.config import ConfigError, Section, load_section


class Demo(Section):
    pacing_s: float = 0.1
    tries: int = 3


def test_defaults_without_a_file():
    assert load_section(Demo, None, "driver") == Demo()


def test_a_toml_section_and_flag_overrides(tmp_path):
    f = tmp_path / "stack.toml"
    f.write_text("[driver]\npacing_s = 0.2\ntries = 5\n[twin]\nother = 1\n")
    cfg = load_section(Demo, f, "driver", {"tries": 2, "pacing_s": None})
    assert cfg.pacing_s == 0.2 and cfg.tries == 2


def test_json_is_accepted(tmp_path):
    f = tmp_path / "stack.json"
    f.write_text('{"driver": {"tries": 4}}')
    assert load_section(Demo, f, "driver").tries == 4


@pytest.mark.parametrize(
    "text,field",
    [
        ("[driver]\ntries = 'many'\n", "tries"),
        ("[driver]\npacnig_s = 1\n", "pacnig_s"),
        ("[driver\n", "TOML"),
    ],
)
def test_errors_name_the_file_and_field(tmp_path, text, field):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_section(Demo, f, "driver")
    assert field in str(err.value) and "bad.toml" in str(err.value)


def test_a_missing_file_is_a_one_line_error(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_section(Demo, tmp_path / "nope.toml", "driver")

import pytest

from common.linefile import LineFileError, complete_lines


def test_a_cut_off_last_line_is_dropped_and_named(tmp_path):
    f = tmp_path / "r.csv"
    f.write_bytes("a,b\n1,2\n3,\xe2\x82".encode("latin-1"))
    read = complete_lines(f)
    assert read.lines == ["a,b", "1,2"] and read.cut_line == 3


def test_whole_files_keep_every_line(tmp_path):
    f = tmp_path / "r.csv"
    f.write_text("a,b\n1,2\n")
    assert complete_lines(f).lines == ["a,b", "1,2"] and complete_lines(f).cut_line is None


def test_a_line_that_is_not_utf8_is_named(tmp_path):
    f = tmp_path / "r.csv"
    f.write_bytes(b"a,b\n\xff\xfe\n1,2\n")
    with pytest.raises(LineFileError, match=r"r.csv:2: not UTF-8"):
        complete_lines(f)


def test_a_missing_file_is_a_one_line_error(tmp_path):
    with pytest.raises(LineFileError, match="cannot read"):
        complete_lines(tmp_path / "none.csv")

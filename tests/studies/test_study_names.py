"""A study's name is the broker's study name (protocol/keys.py: 1–128 ASCII letters, digits, '_', '.', '-'). A name
the schema accepted and the broker refuses made `simreal run` start its broker and workers and then die with a
ProtocolError traceback from `create_study` ('förrester', or a name longer than 128)."""
import pytest

from simreal.protocol.keys import NAME_RE
from simreal.studies import StudyError, parse_study

BODY = """
[task]
kind = "function"
function = "forrester"
[parameters]
x1 = [0.0, 1.0]
"""
MAX_NAME_LENGTH = 128  # NAME_RE's {1,128}


@pytest.mark.parametrize("name", ["förrester", "名前", "x²", "ａｂｃ", "a" * (MAX_NAME_LENGTH + 1), "", "a b", "a.b"])
def test_a_study_name_the_broker_would_refuse_is_named_when_the_file_is_read(name):
    with pytest.raises(StudyError, match="^name must be"):
        parse_study(f"name = {name!r}\n" + BODY)


@pytest.mark.parametrize("name", ["ankle2d", "Arm_Ankle-4D", "0", "a" * MAX_NAME_LENGTH])
def test_every_study_name_the_schema_accepts_is_a_broker_name(name):
    study = parse_study(f"name = {name!r}\n" + BODY)
    assert study.name == name and NAME_RE.match(study.name)

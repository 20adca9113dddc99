"""The late policy: a pure penalty (monotone in lateness, between 0 and the raw score, the cap and the grace
period respected, an excused student keeps the raw score), course.toml and the extensions file read with
clear errors, and the marks a result carries beside its raw scores."""
from __future__ import annotations

from datetime import datetime, timedelta

import pytest
from helpers import scaled
from hypothesis import assume, given
from hypothesis import strategies as st

from grader.course.settings import load_settings, parse_duration, read_extensions
from grader.errors import UsageError
from grader.model.late import Extension, LateInputs, LatePolicy, late_marks, late_percent, penalised
from grader.model.results import NotebookResult, StudentResult
from grader.model.status import Status
from grader.reports.feedback import feedback_markdown
from grader.reports.gradebook import gradebook_csv, summary_table
from grader.reports.gradescope import gradescope_json
from grader.reports.late import duration_text, late_summary
from grader.reports.roster import Roster, RosterRow, read_roster, roster_csv

DEADLINE = datetime(2026, 10, 5, 23, 59)
NOTEBOOKS = ("01_a", "02_b")

policies = st.builds(
    LatePolicy, deadlines=st.just({"01_a": DEADLINE}),
    grace=st.integers(0, 3 * 24 * 60).map(lambda m: timedelta(minutes=m)),
    penalty=st.floats(0, 100), unit=st.sampled_from([timedelta(days=1), timedelta(hours=1)]),
    cap=st.floats(0, 100))
lateness = st.integers(-10 * 86400, 40 * 86400).map(lambda s: timedelta(seconds=s))
raws = st.floats(0, 1000, allow_nan=False)
extensions = st.builds(Extension, excused=st.booleans(),
                       extra=st.integers(0, 10 * 86400).map(lambda s: timedelta(seconds=s)))


@given(policies, raws, lateness, lateness)
@scaled(200)
def test_the_penalty_never_shrinks_with_more_lateness(policy, raw, a, b):
    early, later = sorted((a, b))
    assert penalised(raw, later, policy) <= penalised(raw, early, policy)
    assert late_percent(later, policy) >= late_percent(early, policy)


@given(policies, raws, lateness, extensions)
@scaled(200)
def test_the_score_stays_between_0_and_raw_and_the_cap_holds(policy, raw, late_by, extension):
    after = penalised(raw, late_by, policy, extension)
    assert 0 <= after <= raw
    assert late_percent(late_by, policy) <= policy.cap
    assert raw - after <= raw * policy.cap / 100 + 1e-9


@given(policies, raws, lateness)
@scaled(200)
def test_within_the_grace_period_nothing_is_deducted(policy, raw, late_by):
    assume(late_by <= policy.grace)
    assert penalised(raw, late_by, policy) == raw


@given(policies, raws, lateness, st.integers(0, 10 * 86400))
@scaled(100)
def test_excused_keeps_the_raw_score_and_unknown_times_cost_nothing(policy, raw, late_by, extra):
    assert penalised(raw, late_by, policy, Extension(excused=True, extra=timedelta(seconds=extra))) == raw
    assert penalised(raw, None, policy) == raw


@given(policies, raws, lateness, st.integers(0, 10 * 86400))
@scaled(100)
def test_an_extension_is_the_same_as_a_later_deadline(policy, raw, late_by, extra):
    extension = Extension(extra=timedelta(seconds=extra))
    assert penalised(raw, late_by, policy, extension) == penalised(raw, late_by - extension.extra, policy)


@pytest.mark.parametrize(("late_by", "percent"), [
    (timedelta(minutes=10), 0),             # within 15 min of grace
    (timedelta(minutes=16), 10),            # one started day
    (timedelta(hours=24), 10),              # exactly one day: still the first
    (timedelta(hours=24, seconds=1), 20),   # the second day started
    (timedelta(hours=26), 20),
    (timedelta(days=3, hours=1), 40),       # the fourth day started
    (timedelta(days=30), 50),               # capped
    (-timedelta(hours=1), 0),               # early
])
def test_ten_percent_per_started_day_after_a_grace_of_15_minutes_capped_at_half(late_by, percent):
    policy = LatePolicy({"01_a": DEADLINE}, grace=timedelta(minutes=15), penalty=10, cap=50)
    assert late_percent(late_by, policy) == percent
    assert penalised(80.0, late_by, policy) == pytest.approx(80 * (1 - percent / 100))


def test_per_hour():
    policy = LatePolicy({"01_a": DEADLINE}, penalty=5, unit=timedelta(hours=1), cap=100)
    assert late_percent(timedelta(minutes=1), policy) == 5
    assert late_percent(timedelta(hours=3, minutes=1), policy) == 20


def test_marks_only_for_notebooks_with_a_deadline_and_a_later_time():
    policy = LatePolicy({"01_a": DEADLINE, "02_b": DEADLINE}, penalty=10, cap=50)
    times = {"01_a": DEADLINE + timedelta(hours=26), "02_b": DEADLINE - timedelta(hours=1)}
    (mark,) = late_marks({"01_a": 90.0, "02_b": 50.0, "03_c": 10.0}, times, policy, {})
    assert (mark.notebook, mark.percent, mark.deducted, mark.late_seconds) == ("01_a", 20, 18.0, 26 * 3600)
    assert late_marks({"01_a": 90.0}, {}, policy, {}) == ()  # no submission time: nothing known, nothing deducted
    (excused,) = late_marks({"01_a": 90.0}, times, policy, {"01_a": Extension(excused=True)})
    assert excused.excused and excused.deducted == 0
    (extended,) = late_marks({"01_a": 90.0}, times, policy, {"01_a": Extension(extra=timedelta(days=2))})
    assert extended.deducted == 0 and extended.extended == "2026-10-07 23:59:00"
    assert "within the extension, nothing deducted" in late_summary(extended)


def _student(late=()) -> StudentResult:
    notebooks = (NotebookResult("01_a", Status.GRADED, 90.0, 100.0), NotebookResult("02_b", Status.GRADED, 50.0, 100.0))
    return StudentResult("fay", notebooks, "s", "none", "h", "v", late=late)


def test_the_raw_score_is_kept_beside_the_penalised_one_everywhere():
    policy = LatePolicy({"01_a": DEADLINE}, grace=timedelta(minutes=15), penalty=10, cap=50)
    marks = LateInputs(policy, {"fay": {"01_a": DEADLINE + timedelta(hours=26, minutes=5)}}).marks("fay", {"01_a": 90.0})
    result = _student(marks)
    assert (result.shown_score, result.raw_shown_score, result.score) == (122.0, 140.0, 140.0)
    again = StudentResult.from_json(result.to_json())
    assert again == result and again.late == marks
    header, row = (line.split(",") for line in gradebook_csv([result]).splitlines()[:2])
    cells = dict(zip(header, row))
    assert (cells["01_a"], cells["01_a raw"], cells["total"], cells["raw_total"]) == ("72.00", "90.00", "122.00", "140.00")
    assert "-20% (-18.00 points)" in gradebook_csv([result])
    feedback = feedback_markdown(result)
    assert "01_a: 72.00 / 100.00 (graded)" in feedback and "Total: 122.00 / 200.00 (140.00 before the late penalty)" in feedback
    assert ("The course deducts 10% of the notebook's points for every started day after the deadline after a grace "
            "period of 15 min, at most 50%. Your score: 72.00 (90.00 before the penalty).") in feedback
    gradescope = gradescope_json(result)  # Gradescope applies its own late policy to "score": the raw total
    assert gradescope["score"] == 140.0 and gradescope["output"].startswith(
        "Total: 140.00 / 200.00\nAfter the course's late penalty: 122.00 / 200.00 (the gradebook's figure)\n")
    assert "late penalty" not in gradescope_json(_student())["output"]
    table = summary_table([result])
    assert "late" in table.splitlines()[0] and "-18.00" in table and "1 d 2 h 5 min after the deadline" in table
    assert "late" not in summary_table([_student()]).splitlines()[0]


def test_duration_text():
    assert duration_text(26 * 3600 + 5 * 60 + 59) == "1 d 2 h 5 min" and duration_text(20) == "less than a minute"


# --- course.toml and the extensions file ---------------------------------------------------------------------

GOOD = """
[late]
grace_minutes = 15
penalty_percent = 10
per = "hour"
cap_percent = 50
extensions = "extensions.csv"

[late.deadlines]
01_a = 2026-10-05T23:59:00

[lms.columns]
01_a = "Lab 1 (1001)"
"""


def test_course_toml(tmp_path):
    path = tmp_path / "course.toml"
    path.write_text(GOOD)
    settings = load_settings(path, NOTEBOOKS)
    assert settings.late == LatePolicy({"01_a": DEADLINE}, timedelta(minutes=15), 10, timedelta(hours=1), 50)
    assert settings.extensions == tmp_path / "extensions.csv" and settings.columns == {"01_a": "Lab 1 (1001)"}
    assert load_settings(tmp_path / "none.toml", NOTEBOOKS).late is None


@pytest.mark.parametrize(("text", "message"), [
    ("[late.deadlines]\n01_a = 2026-10-05T23:59:00+02:00", "has a UTC offset; write it in the LMS's local time"),
    ("[late.deadlines]\n01_a = 2026-10-05", "has no time of day"),
    ("[late.deadlines]\n09_z = 2026-10-05T23:59:00", "09_z, not a course notebook"),
    ("[late]\ncap_percent = 150", "cap_percent must be a number between 0 and 100"),
    ("[late]\npenalty_percent = -1", "penalty_percent must be a number between 0 and 100"),
    ("[late]\nper = 'week'", 'per must be "day" or "hour"'),
    ("[late]\ngrace = 15", "[late] has no key grace"),
    ("[lateness]\n", "no table [lateness]"),
    ("[lms.columns]\n01_a = ''", "[lms.columns] must be a table"),
    ("[late\n", "is not valid TOML"),
])
def test_a_wrong_course_toml_says_what_and_where(tmp_path, text, message):
    path = tmp_path / "course.toml"
    path.write_text(text)
    with pytest.raises(UsageError, match=r"course\.toml") as caught:
        load_settings(path, NOTEBOOKS)
    assert message in str(caught.value)


def test_extensions(tmp_path):
    path = tmp_path / "extensions.csv"
    path.write_text("student,notebook,extension,note\nfay,01_a,excused,illness\ngus,*,2d,\nhal,02_b, 36h ,\n")
    found = read_extensions(path, NOTEBOOKS)
    assert found["fay"] == {"01_a": Extension(excused=True)}
    assert found["gus"] == {n: Extension(extra=timedelta(days=2)) for n in NOTEBOOKS}
    assert found["hal"] == {"02_b": Extension(extra=timedelta(hours=36))}
    assert parse_duration("90m") == timedelta(minutes=90) and parse_duration("soon") is None


@pytest.mark.parametrize(("text", "message"), [
    ("student,extension\nfay,2d\n", "missing: notebook"),
    ("student,notebook,extension\nfay,09_z,2d\n", "line 2: '09_z' is not a course notebook"),
    ("student,notebook,extension\nfay,01_a,next week\n", "line 2: extension 'next week' must be excused or"),
    ("student,notebook,extension\n,01_a,2d\n", "line 2: no student"),
])
def test_a_wrong_extensions_file_names_the_line(tmp_path, text, message):
    path = tmp_path / "extensions.csv"
    path.write_text(text)
    with pytest.raises(UsageError, match=r"extensions\.csv") as caught:
        read_extensions(path, NOTEBOOKS)
    assert message in str(caught.value)
    with pytest.raises(UsageError, match="does not exist"):
        read_extensions(tmp_path / "nothing.csv", NOTEBOOKS)


def test_the_roster_round_trips_with_times_and_late_flags(tmp_path):
    rows = [RosterRow("123", "Fay Late", "01_a", "Fay_LATE_123_9_01_a.ipynb", DEADLINE + timedelta(hours=3), True, "123"),
            RosterRow("123", "Fay Late", "02_b", "Fay_123_8_02_b.ipynb", DEADLINE, False, "123"),
            RosterRow("=cmd", "", "01_a", "", None, False, "")]
    path = tmp_path / "roster.csv"
    path.write_text(roster_csv(rows))
    roster = read_roster(path)
    assert roster.rows == tuple(rows)
    assert roster.times() == {"123": {"01_a": DEADLINE + timedelta(hours=3), "02_b": DEADLINE}, "=cmd": {}}
    assert roster.lms_ids() == {"123": "123", "=cmd": "=cmd"} and roster.names() == {"123": "Fay Late"}
    assert Roster().times() == {}


def test_an_older_roster_is_read_and_a_bad_time_is_refused(tmp_path):
    path = tmp_path / "roster.csv"
    path.write_text("student,name,source\n42,Ann,x.ipynb\n")
    assert read_roster(path).names() == {"42": "Ann"} and read_roster(path).times() == {"42": {}}
    path.write_text("student,notebook,submitted\n42,01_a,yesterday\n")
    with pytest.raises(UsageError, match="line 2: submitted 'yesterday' is not a date and time"):
        read_roster(path)
    path.write_text("student,notebook,submitted\n42,01_a,2026-10-05T23:59:00+00:00\n")
    with pytest.raises(UsageError, match="has a UTC offset"):
        read_roster(path)


# --- graded for real: the policy applied by `grade`, an extension granted afterwards ---------------------------

@pytest.mark.slow
def test_an_extension_granted_after_grading_changes_only_that_students_penalty(tmp_path, layout, capsys,
                                                                               sandbox_option):
    """A kit whose course.toml gives 02_quaternions a deadline; fay hands it in 26 h late, ann on time. Then
    the instructor excuses fay in the extensions file: the next run regrades fay alone and says why, her
    feedback and the gradebook say she was excused; ann's result is kept. The kit's master also had a
    Markdown cell edited: `grade` says assignments/ is stale, in one line, and regrades nobody for it."""
    import json
    import shutil

    from grader.cli import main

    kit = tmp_path / "kit"
    shutil.copytree(layout.solutions, kit / "solutions")
    (kit / "assignments").mkdir()
    for item in layout.assignments.iterdir():
        (kit / "assignments" / item.name).symlink_to(item)
    (kit / "course.toml").write_text('[late]\npenalty_percent = 10\ncap_percent = 50\nextensions = "ext.csv"\n'
                                     '[late.deadlines]\n02_quaternions = 2026-10-19T23:59:00\n')
    (kit / "ext.csv").write_text("student,notebook,extension\n")
    subs = tmp_path / "subs"
    for student in ("ann", "fay"):
        (subs / student).mkdir(parents=True)
        shutil.copyfile(layout.examples / "ada_complete" / "02_quaternions.ipynb", subs / student / "02_quaternions.ipynb")
    (subs / "roster.csv").write_text(roster_csv([
        RosterRow("ann", "Ann", "02_quaternions", submitted=datetime(2026, 10, 19, 12, 0)),
        RosterRow("fay", "Fay", "02_quaternions", submitted=datetime(2026, 10, 21, 2, 0))]))
    master = kit / "solutions" / "02_quaternions.ipynb"
    nb = json.loads(master.read_text())
    cell = next(c for c in nb["cells"] if c["cell_type"] == "markdown")
    cell["source"] = "".join(cell["source"]) + " (edited)"
    master.write_text(json.dumps(nb, indent=1))
    out = tmp_path / "out"
    args = ["--root", str(kit), "grade", str(subs), "--out", str(out), "--seed", "late", *sandbox_option]

    def gradebook() -> dict:
        import csv
        return {r["student"]: r for r in csv.DictReader((out / "gradebook.csv").open())}

    assert main(args) == 0
    captured = capsys.readouterr()
    stale = [line for line in captured.err.splitlines() if "assignments/ is stale" in line]
    assert stale == ["warning: assignments/ is stale against solutions/ (02_quaternions): students check against "
                     "other notebooks than the masters graded now; run `kinegrade release`"]
    # 1 d 2 h 1 min late: two started days, 20%
    assert (gradebook()["fay"]["02_quaternions"], gradebook()["fay"]["02_quaternions raw"]) == ("80.00", "100.00")
    assert gradebook()["ann"]["02_quaternions"] == "100.00" and gradebook()["ann"]["late"] == ""
    (kit / "ext.csv").write_text("student,notebook,extension\nfay,02_quaternions,excused\n")
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert "1 result was made with another late policy, submission time or extension: regraded" in printed
    assert "1 graded, 1 unchanged" in printed  # the Markdown edit regraded nobody
    assert gradebook()["fay"]["02_quaternions"] == "100.00" and "excused, nothing deducted" in gradebook()["fay"]["late"]
    assert "excused, nothing deducted. Your score stays 100.00." in (out / "fay" / "feedback.md").read_text()


def test_grade_refuses_a_wrong_course_toml_or_roster_before_grading(tmp_path, layout, capsys):
    from grader.cli import main

    kit = tmp_path / "kit"
    kit.mkdir()
    for name in ("solutions", "assignments"):
        (kit / name).symlink_to(getattr(layout, name))
    (kit / "course.toml").write_text("[late]\ncap_percent = 150\n")
    subs = tmp_path / "subs" / "ann"
    subs.mkdir(parents=True)
    (subs / "02_quaternions.ipynb").write_bytes((layout.examples / "ada_complete" / "02_quaternions.ipynb").read_bytes())
    out = tmp_path / "out"
    assert main(["--root", str(kit), "grade", str(subs.parent), "--out", str(out)]) == 2
    assert "cap_percent must be a number between 0 and 100" in capsys.readouterr().err
    assert main(["--root", str(kit), "grade", str(subs.parent), "--out", str(out), "--roster", str(tmp_path / "no.csv")]) == 2
    assert "--roster" in capsys.readouterr().err and not out.exists()

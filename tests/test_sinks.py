import json

from hypothesis import given
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as m

from groundfdi.events import FAULTS, Event
from groundfdi.sinks import JsonlAlarmLog, mav_severity, read_jsonl, statustext


def ev(**kw) -> Event:
    base = dict(t=12.5, time_boot_s=100.0, sysid=1, pipeline="airspeed", fault="airspeed_sensor",
                sensor="airspeed", state="raised", severity="critical", message="pitot fault",
                estimate={"error_m_s": 6.8}, evidence={}, short="+6.8m/s R1+R2")
    base.update(kw)
    return Event(**base)


def test_statustext_example_and_severity():
    e = ev()
    assert statustext(e) == "FDI AIRSPEED FAULT sys1 +6.8m/s R1+R2"
    assert mav_severity(e) == m.MAV_SEVERITY_CRITICAL
    assert mav_severity(ev(severity="warning")) == m.MAV_SEVERITY_WARNING
    assert mav_severity(ev(state="cleared")) == m.MAV_SEVERITY_NOTICE
    assert statustext(ev(state="cleared")).startswith("FDI AIRSPEED CLEAR sys1")


@given(fault=st.sampled_from(FAULTS + ("signal_missing",)), sysid=st.integers(1, 255),
       short=st.text(max_size=80), state=st.sampled_from(["raised", "cleared"]))
def test_statustext_always_fits_50_ascii(fault, sysid, short, state):
    text = statustext(ev(fault=fault, sysid=sysid, short=short, state=state))
    assert len(text) <= 50
    text.encode("ascii")
    assert f"sys{sysid}" in text


def test_jsonl_is_flushed_per_event_and_appends(tmp_path):
    p = tmp_path / "alarms.jsonl"
    log = JsonlAlarmLog(p)
    log(ev())
    # readable before close: a crash after this loses nothing
    assert read_jsonl(p)[0]["fault"] == "airspeed_sensor"
    log(ev(state="cleared"))
    log.close()
    log2 = JsonlAlarmLog(p)
    log2(ev(sysid=2))
    log2.close()
    recs = read_jsonl(p)
    assert [r["sysid"] for r in recs] == [1, 1, 2]
    assert set(recs[0]) >= {"t", "time_boot_s", "sysid", "pipeline", "fault", "sensor", "state",
                            "severity", "message", "estimate", "evidence"}


def test_torn_last_line_is_skipped(tmp_path):
    p = tmp_path / "a.jsonl"
    p.write_text(json.dumps(ev().to_dict()) + "\n" + '{"t": 1, "sysid"')
    assert len(read_jsonl(p)) == 1

"""A study job's fingerprint: a config key added after studies were recorded leaves the
fingerprint as it was at the value that keeps the old behaviour, so those studies resume."""

from __future__ import annotations

from dataclasses import asdict

from torchhmc.evaluate.job_settings import LATER_GROUP_KEYS, StudyJob
from torchhmc.fingerprint import fingerprint
from torchhmc.initial_pose.auto_search import SearchKnobs
from torchhmc.pipeline.settings import TrackerSettings

#: The paper's cues as studies before the key recorded them (conf/cues/all.yaml then).
OLD_CUES = {"silhouette": 1.0, "dual": 1.0, "skin": 0.5, "edge": 0.0, "sharpness": 30.0}


def _stamp(cues: dict, filt: dict | None = None) -> str:
    job = StudyJob(tracker=TrackerSettings(), out="study", data="walking")
    groups = {"cues": cues, "filter": filt or {"name": "qrs"}}
    return fingerprint(job.fingerprint_settings({"clip": "walking"}, groups, {"budget": 100}))


def test_a_later_key_at_its_old_value_leaves_the_fingerprint() -> None:
    assert LATER_GROUP_KEYS["cues"] == {"silhouette_beyond_image": "outside"}
    before = _stamp(OLD_CUES)
    assert _stamp({**OLD_CUES, "silhouette_beyond_image": "outside"}) == before
    assert _stamp({**OLD_CUES, "silhouette_beyond_image": "unseen"}) != before
    old_filter = {"name": "partitioned_annealed", "reseed": 0.0}
    assert _stamp(OLD_CUES, {**old_filter, "reseed_from": "limits"}) == _stamp(OLD_CUES, old_filter)
    assert _stamp(OLD_CUES, {**old_filter, "reseed_from": "standard_poses"}) != _stamp(
        OLD_CUES, old_filter
    )
    # any other key still counts
    assert _stamp({**OLD_CUES, "skin": 0.6}) != before


def test_init_autos_face_frames_at_one_is_the_fingerprint_of_before() -> None:
    """auto_init.face_frames (added 2026-12-24) at 1, the first frame's vote as before, leaves
    an init=auto job's fingerprint as it was; the new default, 5, changes it (another search)."""

    def stamp(knobs: SearchKnobs, drop_face_frames: bool = False) -> str:
        tracker = TrackerSettings(init="auto", auto_init=knobs)
        settings = StudyJob(tracker=tracker, out="study", data="walking").fingerprint_settings(
            {"clip": "walking"}, {"cues": OLD_CUES}, {"budget": 100}
        )
        if drop_face_frames:  # the knobs as a record made before the key holds them
            settings["auto_init"] = {k: v for k, v in asdict(knobs).items() if k != "face_frames"}
        return fingerprint(settings)

    old = SearchKnobs(face_frames=1)
    assert stamp(old) == stamp(old, drop_face_frames=True)
    assert stamp(SearchKnobs()) != stamp(old, drop_face_frames=True)

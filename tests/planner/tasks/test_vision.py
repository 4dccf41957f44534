"""The vision check: image-processing count, the sensitive pass, the VLM confirm and pick."""

import base64

import cv2
import numpy as np
import pytest

from planner.errors import InvalidInput
from planner.perception import HueRange, SegmentationSettings
from planner.tasks.chat import LLMSettings
from planner.tasks.vision import VisionCheck, VisionSettings
from planner.tasks.vlm import VLMBackend, image_data_url

S = 0.0012  # metres per pixel of the test camera
# pixels -> table: x = S (u - 320), y = -S (v - 240); table x -0.36..0.20 is u 20..487
H = np.array([[S, 0.0, -320 * S], [0.0, -S, 240 * S], [0.0, 0.0, 1.0]])


def table_image(particles, faint=(), radius_px=8):
    """Grey table with saturated discs at ``particles`` and low-saturation ones at ``faint``."""
    img = np.full((480, 640, 3), 128, np.uint8)
    for u, v in particles:
        cv2.circle(img, (int(u), int(v)), radius_px, (220, 40, 40), -1)
    for u, v in faint:  # HSV saturation 40/160 = 0.25: below a third, above 0.2
        cv2.circle(img, (int(u), int(v)), radius_px, (160, 120, 120), -1)
    return img


def px(x, y):
    return (320 + x / S, 240 - y / S)


def test_counts_separate_particles():
    spots = [(100 + 40 * i, 200 + 30 * (i % 3)) for i in range(9)]
    r = VisionCheck().check(table_image(spots))
    assert (r.on_table, r.image_count, r.method) == (9, 9, "image")
    assert r.sensitive_count == 9  # few remain: the sensitive pass ran too


def test_empty_table_counts_zero():
    r = VisionCheck().check(table_image([]))
    assert (r.on_table, r.image_count, r.sensitive_count) == (0, 0, 0)


def test_sensitive_pass_finds_faint_stragglers():
    hue_rule = VisionSettings(segmentation=SegmentationSettings(colours=(HueRange(),)))
    r = VisionCheck(hue_rule).check(table_image([(200, 200)], faint=[(300, 300), (400, 120)]))
    assert (r.image_count, r.sensitive_count, r.on_table, r.method) == (1, 3, 3, "sensitive")


def test_default_rule_counts_unsaturated_particles_at_once():
    # the table-difference default sees the unsaturated discs in its first pass
    r = VisionCheck().check(table_image([(200, 200)], faint=[(300, 300), (400, 120)]))
    assert (r.image_count, r.on_table, r.method) == (3, 3, "image")


def test_sensitive_pass_only_when_few_remain():
    spots = [(60 + 36 * (i % 15), 80 + 36 * (i // 15)) for i in range(30)]
    r = VisionCheck(VisionSettings(sensitive_below=10)).check(
        table_image(spots, faint=[(300, 440)])
    )
    assert (r.on_table, r.sensitive_count) == (30, None)


def test_homography_excludes_the_box(workspace):
    on_table = [px(-0.1, 0.0), px(0.05, 0.1)]
    in_box = [px(0.28, 0.0)]
    img = table_image(on_table + in_box)
    assert VisionCheck().check(img).on_table == 3
    assert VisionCheck(H_table_pixel=H, workspace=workspace).check(img).on_table == 2


def test_hostile_input(workspace):
    with pytest.raises(InvalidInput):
        VisionCheck().check(np.zeros((10, 10), np.uint8))
    with pytest.raises(InvalidInput):
        VisionCheck().check(np.zeros((20, 20, 3), np.float32))
    with pytest.raises(InvalidInput, match="workspace"):
        VisionCheck(H_table_pixel=H)
    with pytest.raises(InvalidInput, match="3x3"):
        VisionCheck(H_table_pixel=np.zeros((3, 3)), workspace=workspace)
    with pytest.raises(InvalidInput, match="vlm_policy"):
        VisionSettings(vlm_policy="vote")
    with pytest.raises(InvalidInput, match="sensitive_saturation_min"):
        VisionSettings(sensitive_saturation_min=2.0)
    with pytest.raises(InvalidInput, match="default"):
        VisionCheck().pick_trajectory(table_image([]), [np.zeros((2, 2))], default=3)


def vlm_for(fake, **kw):
    s = {"timeout_s": 0.3, "retries": 0, "retry_backoff_s": 0.0}
    s.update(kw)
    return VLMBackend(LLMSettings(base_url=fake.url, model="fake-vlm", **s))


def test_vlm_confirms_stragglers_and_gets_the_image(fake_chat):
    fake_chat.content('{"remaining": 2, "reason": "two candies by the wall"}')
    img = table_image([])
    r = VisionCheck(vlm=vlm_for(fake_chat)).check(img)
    assert (r.image_count, r.vlm_count, r.on_table, r.method) == (0, 2, 2, "vlm")
    parts = fake_chat.requests[0]["json"]["messages"][0]["content"]
    url = next(p["image_url"]["url"] for p in parts if p["type"] == "image_url")
    assert url.startswith("data:image/png;base64,")
    png = np.frombuffer(base64.b64decode(url.split(",", 1)[1]), np.uint8)
    decoded = cv2.cvtColor(cv2.imdecode(png, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    np.testing.assert_array_equal(decoded, img)


def test_vlm_policy_max_never_lowers_the_count(fake_chat):
    fake_chat.content('{"remaining": 0}')
    fake_chat.content('{"remaining": 0}')
    img = table_image([(200, 200), (300, 300)])
    assert VisionCheck(vlm=vlm_for(fake_chat)).check(img).on_table == 2
    trust = VisionCheck(VisionSettings(vlm_policy="trust"), vlm=vlm_for(fake_chat))
    assert trust.check(img).on_table == 0


def test_vlm_not_asked_when_many_remain(fake_chat):
    spots = [(60 + 36 * (i % 15), 80 + 36 * (i // 15)) for i in range(30)]
    r = VisionCheck(vlm=vlm_for(fake_chat)).check(table_image(spots))
    assert r.vlm_count is None and fake_chat.requests == []


@pytest.mark.parametrize(
    "script",
    [
        lambda f: f.content("there are a few"),
        lambda f: f.content('{"remaining": -4}'),
        lambda f: f.content('{"remaining": 2.5}'),
        lambda f: f.content('{"remaining": true}'),
        lambda f: f.content('{"remaining": 10000000}'),
        lambda f: f.oversized(),
        lambda f: f.status(500),
        lambda f: f.silent(),
    ],
    ids=["prose", "negative", "float", "bool", "huge", "oversized", "http500", "silent"],
)
def test_vlm_count_failures_fall_back_to_the_image(fake_chat, script):
    script(fake_chat)
    r = VisionCheck(vlm=vlm_for(fake_chat)).check(table_image([(200, 200)]))
    assert (r.on_table, r.vlm_count, r.method) == (1, None, "image")


CANDIDATES = [
    np.array([[-0.20, 0.10], [0.0, 0.05], [0.20, 0.0]]),
    np.array([[-0.15, -0.12], [0.20, 0.0]]),
    np.array([[-0.05, 0.02], [0.20, 0.0]]),
]


@pytest.mark.parametrize(
    "reply, expected",
    [
        ('{"trajectory_index": 1}', 1),
        ('{"start": [-0.06, 0.03]}', 2),  # 1.4 cm from candidate 2's start
        ('{"trajectory_index": 2, "start": [-0.05, 0.02]}', 2),
        ('{"start_px": [153.3, 156.7]}', 0),  # pixel of (-0.20, 0.10)
        ('{"start": [0.10, -0.20]}', 0),  # 0.15 m from every start: default
        ('{"trajectory_index": 3}', 0),  # out of range: default
        ('{"trajectory_index": 1, "start": [-0.05, 0.02]}', 0),  # disagree: default
        ('{"start": ["a", 1]}', 0),
        ('{"reason": "any"}', 0),
    ],
)
def test_vlm_pick_is_validated_against_the_candidates(fake_chat, workspace, reply, expected):
    fake_chat.content(reply)
    check = VisionCheck(vlm=vlm_for(fake_chat), H_table_pixel=H, workspace=workspace)
    assert (
        check.pick_trajectory(table_image([(200, 200)]), CANDIDATES, tolerance_m=0.03) == expected
    )
    text = fake_chat.requests[0]["json"]["messages"][0]["content"][0]["text"]
    assert "trajectory 2: starts at (-0.050, +0.020)" in text


def test_pick_without_vlm_or_on_timeout_is_the_default(fake_chat, workspace):
    img = table_image([(200, 200)])
    assert VisionCheck().pick_trajectory(img, CANDIDATES, default=2) == 2
    fake_chat.silent()
    check = VisionCheck(vlm=vlm_for(fake_chat), workspace=workspace)
    assert check.pick_trajectory(img, CANDIDATES, default=1) == 1


def test_image_data_url_downscales_large_images():
    url = image_data_url(np.zeros((2000, 3000, 3), np.uint8), max_side_px=300)
    png = np.frombuffer(base64.b64decode(url.split(",", 1)[1]), np.uint8)
    assert cv2.imdecode(png, cv2.IMREAD_COLOR).shape == (200, 300, 3)
    with pytest.raises(InvalidInput):
        image_data_url(np.zeros((4, 4), np.uint8))


def test_factory_vision_check_records_and_replays(fake_chat, tmp_path):
    from planner.tasks.factory import TaskPlannerSettings, make_vision_check
    from planner.tasks.recorder import RecorderSettings

    path = str(tmp_path / "vlm.jsonl")
    vlm = LLMSettings(base_url=fake_chat.url, timeout_s=0.5, retries=0)
    img = table_image([(250, 250)])
    assert make_vision_check().check(img).method == "image"  # no VLM configured
    fake_chat.content('{"remaining": 3}')
    rec = TaskPlannerSettings(vlm=vlm, recorder=RecorderSettings("record", path))
    assert make_vision_check(rec).check(img).on_table == 3
    rep = TaskPlannerSettings(vlm=vlm, recorder=RecorderSettings("replay", path))
    r = make_vision_check(rep).check(img)
    assert (r.on_table, r.vlm_count, len(fake_chat.requests)) == (3, 3, 1)

"""A user's session with relmo through the Python client that openapi-generator
makes from the committed openapi/openapi.json, and nothing else: upload real
HDM05 (ASF/AMC) and Bandai Namco (BVH) clips, follow the tasks, pick the
stored skeleton, list, relabel, read segments, query by example, learn
templates, annotate, classify, retrieve, fetch pictures, delete. Each step checks what a user would rely on.

    RELMO_URL=http://127.0.0.1:8080 RELMO_DATA_DIR=../shared/data \
    PYTHONPATH=GENERATED_CLIENT_DIR python3 tests/sdk/scenario.py

tests/sdk/run.sh generates the client, starts a server and runs this.
"""

import os
import sys
import time
from pathlib import Path

import relmo_client as rc

URL = os.environ["RELMO_URL"]
DATA = Path(os.environ["RELMO_DATA_DIR"])
HDM = DATA / "hdm05"
HOPS = [
    HDM / "hopBothLegs1hops/HDM_bd_hopBothLegs1hops_001_120.amc",
    HDM / "hopBothLegs1hops/HDM_bd_hopBothLegs1hops_002_120.amc",
]
ROTATE = HDM / "rotateArmsBothBackward1Reps/HDM_bd_rotateArmsBothBackward1Reps_001_120.amc"
ASF = HDM / "HDM_bd.asf"
BVH = DATA / "bvh/bandai-namco-1/dataset-1_run_normal_001.bvh"


def step(what):
    print(f"-- {what}", flush=True)


def file_part(path):
    """A multipart file as the client takes it: (file name, bytes)."""
    return (path.name, path.read_bytes())


def wait_for(tasks, task):
    """Polls a task until it ends; returns it, failing unless it succeeded."""
    deadline = time.monotonic() + 60
    while task.state in (rc.TaskState.ENQUEUED, rc.TaskState.PROCESSING):
        assert time.monotonic() < deadline, f"task {task.id} still {task.state} after 60 s"
        time.sleep(0.05)
        task = tasks.get_task(task.id)
    assert task.state == rc.TaskState.SUCCEEDED, f"task {task.id}: {task.state} {task.errors}"
    return task


def check_png(data, what):
    assert isinstance(data, (bytes, bytearray)), f"{what}: {type(data)}, not bytes"
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{what}: not a PNG: {data[:16]!r}"
    print(f"   {what}: PNG, {len(data)} bytes")


def check_svg(data, what):
    assert isinstance(data, (bytes, bytearray)), f"{what}: {type(data)}, not bytes"
    assert b"<svg" in data[:500], f"{what}: not an SVG: {data[:80]!r}"
    print(f"   {what}: SVG, {len(data)} bytes")


def main():
    for f in [*HOPS, ROTATE, ASF, BVH]:
        assert f.is_file(), f"missing test data: {f} (set RELMO_DATA_DIR)"
    api = rc.ApiClient(rc.Configuration(host=URL))
    motions = rc.MotionsApi(api)
    tasks = rc.TasksApi(api)
    skeletons = rc.SkeletonsApi(api)
    queries = rc.QueriesApi(api)
    templates = rc.TemplatesApi(api)
    pictures = rc.PicturesApi(api)

    step("upload two hops with their ASF, then a BVH run")
    task = motions.upload_motions(
        motion=[file_part(p) for p in HOPS], skeleton=file_part(ASF), label="hopBothLegs1hops"
    )
    assert task.state in (rc.TaskState.ENQUEUED, rc.TaskState.PROCESSING, rc.TaskState.SUCCEEDED)
    hops = wait_for(tasks, task).motion_ids
    assert len(hops) == 2, hops
    bvh_task = motions.upload_motions(motion=[file_part(BVH)], label="run")
    (run_id,) = wait_for(tasks, bvh_task).motion_ids

    step("upload an arm rotation against the stored skeleton (skeleton_id)")
    hop = motions.get_motion(hops[0])
    assert hop.format == "amc" and hop.fps == 120.0 and hop.skeleton_id, hop
    stored = skeletons.list_skeletons()
    assert stored.total == 1 and stored.results[0].id == hop.skeleton_id, stored
    skel = skeletons.get_skeleton(hop.skeleton_id)
    assert skel.format == "asf" and skel.n_motions == 2, skel
    assert skel.n_standard_joints == 22 and skel.missing_standard_joints == [], skel
    rotate_task = motions.upload_motions(
        motion=[file_part(ROTATE)], skeleton_id=skel.id, label="rotateArmsBothBackward1Reps"
    )
    (rotate_id,) = wait_for(tasks, rotate_task).motion_ids
    assert tasks.get_task(rotate_task.id).progress.done == 1
    recent = tasks.list_tasks(limit=2)
    assert recent.total == 3 and [t.id for t in recent.results] == [rotate_task.id, bvh_task.id], recent

    step("list: all, then by label")
    page = motions.list_motions()
    assert page.total == 4, page
    assert {m.id for m in page.results} == {*hops, run_id, rotate_id}
    by_label = motions.list_motions(label="hopBothLegs1hops", limit=1)
    assert by_label.total == 2 and len(by_label.results) == 1, by_label
    run = motions.get_motion(run_id)
    assert run.format == "bvh" and run.label == "run" and run.n_frames == 24, run

    step("relabel and rename the run, read its segments")
    run = motions.update_motion(run_id, rc.MotionPatch(label="jog", name="a jog"))
    assert run.label == "jog" and run.name == "a jog", run
    assert [m.id for m in motions.list_motions(label="jog").results] == [run_id]
    # the spec says a name has a non-space character (minLength 1, pattern
    # \S), so the generated model refuses an empty one before any request;
    # the server's own 422 for it is tested in tests/api.rs
    try:
        rc.MotionPatch(name="")
        raise AssertionError("the generated model took an empty name")
    except ValueError as e:  # pydantic's ValidationError is a ValueError
        assert "name" in str(e), e
    segs = motions.get_segments(hops[0])
    assert segs.fps == 120.0 and segs.fps_30 == 30.0, segs.fps
    lower = next(s for s in segs.sub_indices if s.sub_index == "lower")
    first, last = lower.segments[0], lower.segments[-1]
    assert first.start_frame == 0 and first.start_frame_30 == 0, first
    assert last.end_frame == segs.n_frames - 1 and last.end_frame_30 == segs.n_frames_30 - 1, last
    assert last.end_s == segs.n_frames / segs.fps, last

    step("query by example: the first half second of a hop, legs only")
    body = rc.QueryBody(
        example=rc.ExampleBody(motion_id=hops[0], from_s=0.0, to_s=0.5),
        body_part="legs",
        mode="adaptive",
    )
    result = queries.run_query(body)
    assert result.hits, "the query found nothing, not even its own example"
    found = {h.motion_id for h in result.hits}
    assert hops[0] in found, result
    for h in result.hits:
        assert 0 <= h.start_frame <= h.end_frame and h.start_s <= h.end_s, h
    print(f"   {result.n_hits} hits in {sorted(found)}")

    step("learn a template per class from the stored motions")
    hop_t = templates.learn_template(
        rc.LearnBody(name="hop", examples=[rc.ExampleRef(motion_id=m) for m in hops])
    )
    rotate_t = templates.learn_template(
        rc.LearnBody(name="rotate", examples=[rc.ExampleRef(motion_id=rotate_id)])
    )
    assert hop_t.name == "hop" and len(hop_t.examples) == 2, hop_t
    listed = templates.list_templates()
    assert [t.id for t in listed.results] == [hop_t.id, rotate_t.id], listed

    step("annotate a hop with every template")
    ann = templates.annotate_motion(rc.AnnotateBody(motion_id=hops[1]))
    assert set(ann.curves) == {"hop", "rotate"}, ann.curves.keys()
    assert any(h.label == "hop" for h in ann.hits), ann.hits
    print(f"   {len(ann.hits)} hits: {sorted({h.label for h in ann.hits})}")

    step("classify the hop and the arm rotation")
    best = templates.classify_motion(rc.ClassifyBody(motion_id=hops[1])).ranking[0]
    assert best.label == "hop", best
    best = templates.classify_motion(rc.ClassifyBody(motion_id=rotate_id)).ranking[0]
    assert best.label == "rotate", best

    step("retrieve the hop template over the whole store")
    got = templates.retrieve_template_hits(hop_t.id, rc.RetrieveBody(tau=0.1))
    assert {h.motion_id for h in got.hits} >= set(hops[1:]), got.hits
    assert got.cells_computed > 0 and got.cells_computed <= got.cells_total, got

    step("pictures: PNG and SVG")
    check_png(pictures.render_feature_matrix_png(hops[0], rate="30", width=800), "feature matrix")
    check_svg(pictures.render_feature_matrix_svg(run_id, from_s=0.0, to_s=0.5), "feature matrix")
    check_svg(pictures.render_template_svg(hop_t.id), "template")
    check_png(pictures.render_template_png(rotate_t.id), "template")
    check_png(pictures.render_query_hits_png(body, width=600), "query hits")
    check_svg(pictures.render_annotation_svg(rc.AnnotateBody(motion_id=hops[1])), "annotation")

    step("errors come back as the API's JSON")
    try:
        motions.get_motion("m-none")
        raise AssertionError("an unknown motion was found")
    except rc.ApiException as e:
        assert e.status == 404 and '"code":"not_found"' in e.body.replace(" ", ""), e

    step("delete everything")
    for t in (hop_t, rotate_t):
        templates.delete_template(t.id)
    for m in [*hops, run_id, rotate_id]:
        motions.delete_motion(m)
    assert motions.list_motions().total == 0
    assert templates.list_templates().total == 0
    print("sdk scenario: passed")


if __name__ == "__main__":
    try:
        main()
    except (AssertionError, rc.ApiException) as e:
        print(f"sdk scenario: FAILED: {e}", file=sys.stderr)
        raise

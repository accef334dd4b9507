"""Renderer: analytic ray-capsule hits vs a sampled oracle, tiled vs dense, label consistency, body coverage
of visible joints, determinism, frame-range independence, RGB."""

from __future__ import annotations

import math

import pytest
import torch

from epfv2_zoo.data.synthetic import default_rig, generate_motion, headset_b_rig, render_motion, sample_subject
from epfv2_zoo.data.synthetic.render import intersect, ray_capsule_distance, rig_rays, world_rays
from epfv2_zoo.data.synthetic.sequence import body_geometry, render_sequence
from epfv2_zoo.geometry.rig import project_to_views, unproject_from_views
from epfv2_zoo.geometry.transforms import apply_transform, invert_transform

SMALL = (48, 60)


@pytest.fixture(scope="module")
def clip():
    subject = sample_subject(7)
    motion = generate_motion(7, 10, subject)
    rendered = render_sequence(motion.joints_world, default_rig(SMALL), seed=7,
                               world_from_head=motion.world_from_head, subject=subject)
    return motion, subject, rendered


def _segment_distance(p: torch.Tensor, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    ba = b - a
    s = (((p - a) * ba).sum(-1) / (ba * ba).sum(-1).clamp_min(1e-12)).clamp(0, 1)
    return (p - (a + s[..., None] * ba)).norm(dim=-1)


def test_ray_capsule_distance_matches_a_sampled_oracle():
    g = torch.Generator().manual_seed(0)
    n = 200
    origins = torch.zeros(n, 3, dtype=torch.float64)
    dirs = torch.randn(n, 3, generator=g, dtype=torch.float64)
    dirs = dirs / dirs.norm(dim=-1, keepdim=True)
    a = torch.randn(n, 3, generator=g, dtype=torch.float64) * 0.15 + dirs * 1.2  # near each ray
    b = a + torch.randn(n, 3, generator=g, dtype=torch.float64) * 0.3
    b[:20] = a[:20]  # spheres
    r = 0.05 + 0.2 * torch.rand(n, generator=g, dtype=torch.float64)
    t = ray_capsule_distance(origins, dirs, a, b, r)
    # Oracle: march along the ray and find the first sample inside the capsule.
    steps = torch.linspace(0, 4, 8001, dtype=torch.float64)  # 0.5 mm steps
    pts = origins[:, None] + steps[None, :, None] * dirs[:, None]
    inside = _segment_distance(pts, a[:, None], b[:, None]) <= r[:, None]
    first = torch.where(inside.any(1), steps[inside.float().argmax(1)], torch.tensor(math.inf, dtype=torch.float64))
    assert 40 < int(torch.isfinite(first).sum()) < n - 20
    assert torch.equal(torch.isfinite(t), torch.isfinite(first))
    hit = torch.isfinite(t)
    assert float((t[hit] - first[hit]).abs().max()) < 5.1e-4
    # The hit point lies on the surface.
    p = origins[hit] + t[hit, None] * dirs[hit]
    assert torch.allclose(_segment_distance(p, a[hit], b[hit]), r[hit], atol=1e-9)


def test_origin_inside_a_capsule_sees_nothing_of_it():
    o = torch.zeros(1, 3)
    d = torch.tensor([[0.0, 0.0, 1.0]])
    t = ray_capsule_distance(o, d, torch.tensor([[0.0, -1.0, 0.0]]), torch.tensor([[0.0, 1.0, 0.0]]), torch.tensor([0.3]))
    assert torch.isinf(t).all()


def test_tiled_intersection_equals_dense(clip):
    motion, subject, rendered = clip
    rays = rig_rays(default_rig(SMALL))
    pose = rendered.batch.world_from_headset[0, :3]
    body = body_geometry(motion.joints_world[:3], subject, 1)
    t, index, _ = intersect(rays, pose, body)
    origins, dirs = world_rays(rays, pose)
    dense = ray_capsule_distance(origins[:, :, None, None], dirs[:, :, :, None], body.starts[:, None, None],
                                 body.ends[:, None, None], body.radii)
    t_dense, k_dense = dense.min(-1)
    assert torch.equal(torch.isfinite(t), torch.isfinite(t_dense))
    assert torch.allclose(t[torch.isfinite(t)], t_dense[torch.isfinite(t_dense)])
    assert torch.equal(index[torch.isfinite(t)], k_dense[torch.isfinite(t)])


def test_batch_contents_and_label_consistency(clip):
    _, subject, rendered = clip
    b = rendered.batch
    assert b.images.shape == (1, 10, 4, 1, *SMALL)
    assert float(b.images.min()) >= 0.0 and float(b.images.max()) <= 1.0 and float(b.images.std()) > 0.02
    joints_headset = apply_transform(invert_transform(b.world_from_headset), b.joints_world)
    assert torch.allclose(joints_headset, b.joints_headset, atol=1e-6)
    pixels, valid = project_to_views(b.rig, b.joints_headset)
    assert float((pixels - b.joints_2d).abs().max()) <= 1e-5
    assert torch.equal(valid, b.visibility)
    assert b.joint_valid.all() and b.frame_valid.all()
    assert b.subject.shape == (1, 1) and abs(float(b.subject) - subject.height) < 1e-6
    assert torch.allclose(b.body_scales[0], subject.bone_scales, atol=1e-4)
    assert b.sequence_ids == ["synthetic"] and torch.equal(b.frame_indices[0], torch.arange(10))


def test_visibility_agrees_with_depth_and_image_bounds(clip):
    _, _, rendered = clip
    b = rendered.batch
    h, w = SMALL
    u, v = b.joints_2d[..., 0], b.joints_2d[..., 1]
    inside = (u >= -0.5) & (u <= w - 0.5) & (v >= -0.5) & (v <= h - 0.5)
    assert not bool((b.visibility & ~inside).any())
    # Visible joints: the ray of their 2D label points at the joint (in front of the camera).
    rays = unproject_from_views(b.rig, b.joints_2d)
    to_joint = b.joints_headset[:, :, None] - rays.origins
    to_joint = to_joint / to_joint.norm(dim=-1, keepdim=True)
    cos = (to_joint * rays.directions).sum(-1)
    assert float(cos[b.visibility].min()) > 1 - 1e-6
    # Inside the image but marked invisible never happens for points the model can project.
    assert bool(b.visibility.any(-1).all())


def test_rendered_body_covers_visible_joints(clip):
    _, _, rendered = clip
    b, render = rendered.batch, rendered.render
    h, w = SMALL
    px = b.joints_2d[0].round().long()                         # (T, V, J, 2)
    u, v = px[..., 0].clamp(0, w - 1), px[..., 1].clamp(0, h - 1)
    t_idx = torch.arange(px.shape[0])[:, None, None].expand_as(u)
    v_idx = torch.arange(px.shape[1])[None, :, None].expand_as(u)
    on_body = render.body_mask[t_idx, v_idx, v, u]
    vis = b.visibility[0]
    frac = float(on_body[vis].float().mean())
    print(f"\nbody mask at visible joints: {frac:.3f} of {int(vis.sum())}")
    assert frac >= 0.9
    # Where the body is hit, the surface is in front of the joint (z-buffer depth <= joint distance).
    cams = b.rig.headset_from_camera[0, :, :3, 3]                # (V, 3)
    dist = (b.joints_headset[0][:, None] - cams[None, :, None]).norm(dim=-1)
    depth = render.depth[t_idx, v_idx, v, u]
    ok = vis & on_body
    assert float((depth[ok] <= dist[ok] + 0.02).float().mean()) > 0.95


def test_deterministic_and_seed_dependent():
    motion = generate_motion(2, 4)
    kwargs = dict(rig=default_rig((32, 40)), world_from_head=motion.world_from_head)
    a = render_motion(motion.joints_world, seed=5, **kwargs)
    b = render_motion(motion.joints_world, seed=5, **kwargs)
    c = render_motion(motion.joints_world, seed=6, **kwargs)
    assert torch.equal(a.images, b.images)
    assert not torch.equal(a.images, c.images)


def test_sub_range_renders_the_same_pixels():
    subject = sample_subject(4)
    motion = generate_motion(4, 8, subject)
    rig = default_rig((32, 40))
    full = render_motion(motion.joints_world, rig, seed=1, world_from_head=motion.world_from_head, subject=subject)
    part = render_motion(motion.joints_world[3:6], rig, seed=1, world_from_head=motion.world_from_head[3:6],
                         subject=subject, frame_indices=torch.arange(3, 6))
    # float32 shading sums in another order on some CPUs (up to ~3e-5 here); far below one 8-bit grey level (4e-3)
    assert torch.allclose(full.images[:, 3:6], part.images, atol=1e-4)


def test_rgb_headset_b_and_joints_only_input():
    motion = generate_motion(9, 3)
    rig = headset_b_rig((32, 40), channels=3)
    b = render_motion(motion.joints_world, rig, seed=0)  # head pose derived from the joints
    assert b.images.shape == (1, 3, 3, 3, 32, 40)
    assert b.rig.model_names == ("kannala_brandt",)
    assert float((b.images[:, :, :, 0] - b.images[:, :, :, 1]).abs().max()) > 0  # colour, not grey
    with pytest.raises(ValueError, match="joints_world"):
        render_motion(motion.joints_world[:, :10], rig)

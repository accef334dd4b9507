"""Synthetic egocentric data: sampled bodies, procedural motion, headset rigs, a ray-casting renderer and
a clip dataset with deterministic splits. Plain torch + numpy (no Lightning).

Entry points: :func:`generate_motion` (procedural 30 fps motion), :func:`render_motion` (joints ->
labelled :class:`~epfv2_zoo.data.batch.EgoBatch`), :func:`default_rig` / :func:`headset_b_rig` (and how each is worn, :func:`get_mount`),
:class:`SyntheticConfig` + :class:`SyntheticEgoDataset`, :func:`load_bvh` / :func:`load_asf_amc` (import BVH or
CMU ASF/AMC motion), :class:`MotionLibrary` (a folder of mocap files retargeted onto the synthetic subjects).
"""

from epfv2_zoo.data.synthetic.asf_amc import CMU_JOINT_MAP, load_asf_amc, parse_amc, parse_asf
from epfv2_zoo.data.synthetic.bvh import load_bvh, parse_bvh
from epfv2_zoo.data.synthetic.dataset import SPLITS, SyntheticConfig, SyntheticEgoDataset, sequence_seeds
from epfv2_zoo.data.synthetic.headset import (EGOBODY3M_MOUNT, HeadsetMount, head_from_headset, head_pose_from_joints,
                                             headset_pose)
from epfv2_zoo.data.synthetic.mocap import MotionLibrary, retarget
from epfv2_zoo.data.synthetic.motion import ACTIVITIES, FPS, Motion, all_kinds, generate_motion
from epfv2_zoo.data.synthetic.rigs import HEADSET_B_MOUNT, PAPER_IMAGE_SIZE, default_rig, get_mount, get_rig, headset_b_rig
from epfv2_zoo.data.synthetic.scene import DEFAULT_STYLE, SHIFTED_STYLE, Scene, SceneStyle, sample_scene
from epfv2_zoo.data.synthetic.sequence import RenderedSequence, render_motion, render_sequence
from epfv2_zoo.data.synthetic.subject import Subject, sample_subject

__all__ = [
    "ACTIVITIES", "CMU_JOINT_MAP", "DEFAULT_STYLE", "EGOBODY3M_MOUNT", "FPS", "HEADSET_B_MOUNT", "HeadsetMount", "Motion", "MotionLibrary", "PAPER_IMAGE_SIZE", "RenderedSequence", "SHIFTED_STYLE",
    "SPLITS", "Scene", "SceneStyle", "Subject", "SyntheticConfig", "SyntheticEgoDataset", "all_kinds", "default_rig",
    "generate_motion", "get_mount", "get_rig", "head_from_headset", "head_pose_from_joints", "headset_b_rig",
    "headset_pose", "load_asf_amc", "load_bvh", "parse_amc", "parse_asf", "parse_bvh", "render_motion",
    "render_sequence", "retarget", "sample_scene",
    "sample_subject", "sequence_seeds",
]

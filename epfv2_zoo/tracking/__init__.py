"""Run a model on a user's own recording (``epfv2 track``): read and check a recording (frames, rig, headset poses),
stream it through the KV-cache tracker, write the predictions file and the overlays."""

from epfv2_zoo.tracking.output import TrackOutput
from epfv2_zoo.tracking.poses import read_poses, write_pose_csv
from epfv2_zoo.tracking.recording import Recording, open_recording
from epfv2_zoo.tracking.run import track, write_visuals

__all__ = ["Recording", "TrackOutput", "open_recording", "read_poses", "track", "write_pose_csv", "write_visuals"]

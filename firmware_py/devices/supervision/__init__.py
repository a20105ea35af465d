"""Link supervision beside the devices: retries with backoff, the joint bus heartbeat, reconnects, torque
recovery (one supervisor per device family), reporting through a `SupervisionSink` the daemon provides."""
from .health import NEEDS_REOPEN, TRANSIENT, DeviceHealth, error_kind
from .joint_bus import HEARTBEAT_MISSES, JointBusSupervisor
from .pan import PanSupervisor
from .sink import SupervisionSink

__all__ = ["HEARTBEAT_MISSES", "NEEDS_REOPEN", "TRANSIENT", "DeviceHealth", "JointBusSupervisor",
           "PanSupervisor", "SupervisionSink", "error_kind"]

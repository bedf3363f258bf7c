# Source me: the SSMA environment (venv + catkin devel space), ROS bound to loopback.
_ssma_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
source "$_ssma_root/.venv/bin/activate"
if [[ -f "$_ssma_root/devel/setup.bash" ]]; then
  # shellcheck disable=SC1091
  source "$_ssma_root/devel/setup.bash"
fi
# Loopback only, unless told otherwise: SSMA_ROS_IP=<this machine's address> exposes the
# nodes to the network (ROS 1 has no authentication: see the README's "Security").
export ROS_IP="${SSMA_ROS_IP:-127.0.0.1}"
export ROS_HOSTNAME="$ROS_IP"
export ROS_MASTER_URI="${ROS_MASTER_URI:-http://$ROS_IP:11311}"
# roscpp's XML-RPC servers bind every interface whatever ROS_IP says: on loopback, this
# shim (src/ssma_sim/src/tools/bind_loopback.c) binds them to 127.0.0.1 too.
_ssma_shim="$_ssma_root/devel/lib/libssma_bind_loopback.so"
if [[ "$ROS_IP" == 127.* && -f "$_ssma_shim" && ":${LD_PRELOAD:-}:" != *":$_ssma_shim:"* ]]; then
  export LD_PRELOAD="$_ssma_shim${LD_PRELOAD:+:$LD_PRELOAD}"
fi
unset _ssma_shim
export SSMA_ROOT="$_ssma_root"
export EGL_PLATFORM=surfaceless
export PYTHONDONTWRITEBYTECODE=1
unset _ssma_root

# Source me: the SSMA environment (venv + catkin devel space), ROS bound to loopback.
_ssma_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
source "$_ssma_root/.venv/bin/activate"
if [[ -f "$_ssma_root/devel/setup.bash" ]]; then
  # shellcheck disable=SC1091
  source "$_ssma_root/devel/setup.bash"
fi
export ROS_IP=127.0.0.1
export ROS_HOSTNAME=127.0.0.1
export ROS_MASTER_URI="${ROS_MASTER_URI:-http://127.0.0.1:11311}"
export SSMA_ROOT="$_ssma_root"
export EGL_PLATFORM=surfaceless
export PYTHONDONTWRITEBYTECODE=1
unset _ssma_root

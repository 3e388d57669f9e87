# A Ray cluster of machines you already have (Ray's "local" provider): one head, N workers.
#   ray up docs/cluster.yaml          # start it (from your laptop, over SSH)
#   ray attach docs/cluster.yaml      # a shell on the head
#   ray down docs/cluster.yaml        # stop it
# Every node needs the same visavoid checkout at the same path, set up with ./setup.sh, and
# the shared folder (see docs/cluster.md) mounted at the same path.
cluster_name: visavoid

provider:
  type: local
  head_ip: 192.168.1.10 # the head: runs the command, writes the datasets and reports
  worker_ips: [192.168.1.11, 192.168.1.12, 192.168.1.13]

auth:
  ssh_user: robot
  ssh_private_key: ~/.ssh/id_ed25519

# a fixed set of machines: no autoscaling
min_workers: 3
max_workers: 3
upscaling_speed: 1.0
idle_timeout_minutes: 5

# the project and its shared data folder must already be on every node
file_mounts: {}
setup_commands:
  - cd ~/visavoid && ./setup.sh && .venv/bin/pip install -q -e '.[cluster]'
  - mountpoint -q /srv/visavoid || echo "mount the shared folder at /srv/visavoid" >&2

head_start_ray_commands:
  - ~/visavoid/.venv/bin/ray stop
  - >-
    MUJOCO_GL=egl OMP_NUM_THREADS=1 ~/visavoid/.venv/bin/ray start --head --port=6379
    --autoscaling-config=~/ray_bootstrap_config.yaml --num-cpus=$(nproc)

worker_start_ray_commands:
  - ~/visavoid/.venv/bin/ray stop
  - >-
    MUJOCO_GL=egl OMP_NUM_THREADS=1 ~/visavoid/.venv/bin/ray start --address=$RAY_HEAD_IP:6379
    --num-cpus=$(nproc)

# A Ray cluster of machines you already have, for `ray up docs/ray-cluster.yaml` (Ray's
# "local" provider: it reaches each machine over SSH, installs, and starts Ray on it).
# Fill in the addresses and the SSH user; every machine needs Python 3.11 and the same
# shared folder for the runs (here /shared, e.g. NFS). See docs/scaling.md.
cluster_name: vectorpilot

provider:
    type: local
    head_ip: 10.0.0.10
    worker_ips: [10.0.0.11, 10.0.0.12, 10.0.0.13]

auth:
    ssh_user: ubuntu
    ssh_private_key: ~/.ssh/id_ed25519

max_workers: 3

# The project's install: torch pinned first (on machines without a GPU, point pip at
# PyTorch's CPU wheels with --index-url to skip the CUDA build), then vectorpilot with Ray
# from the checkout synced below.
file_mounts:
    ~/vectorpilot: .
rsync_exclude: [".venv", "out", "runs", "**/__pycache__"]
setup_commands:
    - python3 -m venv ~/vp
    - ~/vp/bin/pip install --quiet torch==2.13.0
    - ~/vp/bin/pip install --quiet -e ~/vectorpilot

head_start_ray_commands:
    - ~/vp/bin/ray stop
    - ~/vp/bin/ray start --head --port=6379 --autoscaling-config=~/ray_bootstrap_config.yaml --disable-usage-stats
worker_start_ray_commands:
    - ~/vp/bin/ray stop
    - ~/vp/bin/ray start --address=$RAY_HEAD_IP:6379 --disable-usage-stats

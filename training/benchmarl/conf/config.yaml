# Primary config of `python -m training.benchmarl_run` (barswarm-benchmarl): BenchMARL's own
# config.yaml, with BenchMARL's algorithm, model and experiment groups found on the search
# path and the barswarm task family in task/barswarm/.
defaults:
  - experiment: base_experiment
  - algorithm: ???
  - task: ???
  - model: layers/mlp
  - model@critic_model: layers/mlp
  - _self_

seed: 0
# torch intra-op threads (1 leaves the other core to the env and to others)
torch_threads: 1

# where the barswarm policy (config.json + policy.pt, for training.compare) is written after the
# run; null: <experiment folder>/barswarm_policy
export_dir: null

experiment:
  # BenchMARL's default also lists wandb, which barswarm does not install
  loggers: [csv]
  # barswarm's TorchRL env has no batched render
  render: false

hydra:
  run:
    dir: runs/benchmarl/${now:%Y-%m-%d_%H-%M-%S}
  searchpath:
    - pkg://benchmarl.conf

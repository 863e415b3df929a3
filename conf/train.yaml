# Train the wind surrogate:             python train.py experiment=smoke
# Sweep widths (one job each):          python train.py -m experiment=smoke model.width=8,12
# Evaluate a checkpoint on held-out:    python train.py mode=eval ckpt_path=/path/to/best.ckpt
# Full scale (paper):                   python train.py experiment=paper
defaults:
  - _self_
  - paths: default
  - hydra: default
  - data: default
  - model: cpu_small
  - trainer: cpu
  - callbacks: default
  - logger: wandb        # offline by default (conf/logger/wandb.yaml); logger=csv for plain files
  - experiment: null
  - hparams_search: null
  - debug: null

task_name: train
# train: fit, then test the best checkpoint; eval: held-out metrics, baselines and figures of ckpt_path.
mode: train
seed: 0
# torch's intra-op threads; null: torch's choice (one per core). On cores other work shares, one thread
# is usually faster than two (bench/training.py measures both).
threads: null
# train: resume from this checkpoint; eval: the checkpoint to evaluate.
ckpt_path: null
test_after_fit: true
# What run() returns to a sweeper (Optuna minimises it).
optimized_metric: val/nl2
# When set, write a synthetic dataset (windplan.data.synthetic) into data.data_dir first:
# a stand-in until the LBM dataset exists; see conf/experiment/smoke.yaml.
synthetic: null

eval:
  split: test          # split(s) to report: test (unseen geometries), heldout (unseen families), or [test, heldout]
  sample: 0            # which of its samples the prediction figure shows
  baseline_samples: 256  # training samples averaged for the mean-field baselines

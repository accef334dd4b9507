# Overlay: DDP over several nodes of GPUs (Lightning launches or joins the processes; litdata shards split by node and
# rank). The batch size is per process: the global batch is batch_size x devices x num_nodes.
#   epfv2 fit --config egobody3m_r18 --config overlays/shards_egobody3m --config overlays/multinode \
#       --trainer.num_nodes 4 --trainer.devices 8
# torchrun, one launch per node (Lightning reads torchrun's environment; devices = --nproc-per-node):
#   torchrun --nnodes 4 --nproc-per-node 8 --node-rank $NODE_RANK --master-addr $MASTER --master-port 29500 \
#       $(which epfv2) fit --config egobody3m_r18 --config overlays/multinode --trainer.num_nodes 4 --trainer.devices 8
# SLURM (one task per GPU; Lightning reads SLURM's environment):
#   #SBATCH --nodes 4 --ntasks-per-node 8 --gpus-per-node 8
#   srun epfv2 fit --config egobody3m_r18 --config overlays/multinode --trainer.num_nodes 4 --trainer.devices 8
trainer:
  accelerator: gpu
  strategy: ddp
  num_nodes: 2                     # nodes; set to the allocation
  devices: 8                       # GPUs per node
  sync_batchnorm: true             # BatchNorm statistics over the global batch (ResNet backbones)

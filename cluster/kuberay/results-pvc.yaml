# Shared storage for experiment directories (checkpoints, result.json, TensorBoard logs):
# Tune's storage_path must be reachable from every node, so head and workers mount one
# ReadWriteMany volume at /home/ray/results (or point training.output_dir at s3://... instead).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: coopmarl-results
spec:
  accessModes: [ReadWriteMany]
  resources:
    requests:
      storage: 20Gi

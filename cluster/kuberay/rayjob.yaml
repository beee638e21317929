# KubeRay RayJob (ray.io/v1): creates a RayCluster, runs one `coopmarl tune` sweep on it and
# deletes the cluster afterwards (shutdownAfterJobFinishes). The submitter pod runs
# `ray job submit` against the head's dashboard and needs the token as well.
# To resume an interrupted sweep, apply it again with `--resume` added to the entrypoint
# (the experiment directory lives on the coopmarl-results PVC).
apiVersion: ray.io/v1
kind: RayJob
metadata:
  name: coopmarl-tune
spec:
  entrypoint: coopmarl tune tune_configs/maintenance/convmaac_star.yaml --address auto --set training.output_dir=/home/ray/results
    --json
  shutdownAfterJobFinishes: true
  ttlSecondsAfterFinished: 600
  backoffLimit: 0
  submitterPodTemplate:
    spec:
      restartPolicy: Never
      containers:
      - name: submitter
        image: REGISTRY/coopmarl:0.1.0
        env:
        - name: RAY_AUTH_MODE
          value: token
        - name: RAY_AUTH_TOKEN
          valueFrom:
            secretKeyRef:
              name: coopmarl-ray-token
              key: token
  rayClusterSpec:
    rayVersion: 2.60.1
    headGroupSpec:
      rayStartParams:
        num-cpus: '2'
        dashboard-host: 0.0.0.0
      template:
        spec:
          containers:
          - name: ray-head
            image: REGISTRY/coopmarl:0.1.0
            env:
            - name: RAY_AUTH_MODE
              value: token
            - name: RAY_AUTH_TOKEN
              valueFrom:
                secretKeyRef:
                  name: coopmarl-ray-token
                  key: token
            resources:
              requests:
                cpu: '2'
                memory: 6Gi
              limits:
                cpu: '2'
                memory: 6Gi
            volumeMounts:
            - name: results
              mountPath: /home/ray/results
            ports:
            - containerPort: 6379
              name: gcs
            - containerPort: 8265
              name: dashboard
            - containerPort: 10001
              name: client
          volumes:
          - name: results
            persistentVolumeClaim:
              claimName: coopmarl-results
    workerGroupSpecs:
    - groupName: cpu
      replicas: 2
      minReplicas: 0
      maxReplicas: 4
      rayStartParams:
        num-cpus: '4'
      template:
        spec:
          containers:
          - name: ray-worker
            image: REGISTRY/coopmarl:0.1.0
            env:
            - name: RAY_AUTH_MODE
              value: token
            - name: RAY_AUTH_TOKEN
              valueFrom:
                secretKeyRef:
                  name: coopmarl-ray-token
                  key: token
            resources:
              requests:
                cpu: '4'
                memory: 8Gi
              limits:
                cpu: '4'
                memory: 8Gi
            volumeMounts:
            - name: results
              mountPath: /home/ray/results
          volumes:
          - name: results
            persistentVolumeClaim:
              claimName: coopmarl-results

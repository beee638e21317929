# KubeRay RayCluster (ray.io/v1): a long-lived coopmarl cluster. `kubectl apply -f` this, then
#   kubectl port-forward svc/coopmarl-head-svc 10001 8265
# and run sweeps from the head pod:  kubectl exec -it <head pod> -- coopmarl tune tune_configs/... --address auto
# Token auth: every container gets RAY_AUTH_MODE=token and RAY_AUTH_TOKEN from the
# coopmarl-ray-token Secret (auth-token-secret.yaml). Results go to the PVC coopmarl-results.
apiVersion: ray.io/v1
kind: RayCluster
metadata:
  name: coopmarl
spec:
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

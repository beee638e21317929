# The Ray auth token as a Kubernetes Secret, read by the head, the workers and the
# RayJob submitter (RAY_AUTH_TOKEN). Do not commit a real token: create it with
#   kubectl create secret generic coopmarl-ray-token --from-literal=token="$(python -c 'import secrets; print(secrets.token_hex(32))')"
# or replace the placeholder below and `kubectl apply -f` this file.
apiVersion: v1
kind: Secret
metadata:
  name: coopmarl-ray-token
type: Opaque
stringData:
  token: REPLACE_WITH_A_RANDOM_TOKEN

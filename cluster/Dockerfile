# Image for `ray up` and KubeRay: Ray 2.60.1 + coopmarl (CPU). Build from the repo root:
#   docker build -f cluster/Dockerfile -t REGISTRY/coopmarl:0.1.0 . && docker push REGISTRY/coopmarl:0.1.0
FROM rayproject/ray:2.60.1-py311-cpu
WORKDIR /home/ray/coopmarl
COPY --chown=ray:users pyproject.toml README.md ./
COPY --chown=ray:users requirements requirements
COPY --chown=ray:users envs envs
COPY --chown=ray:users rllib_ext rllib_ext
COPY --chown=ray:users tune_configs tune_configs
RUN pip install --no-cache-dir torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu \
 && pip install --no-cache-dir -c requirements/lock.txt .

# thermoloco on Kubernetes: one learner (StatefulSet with a volume for its checkpoints), N actors
# (Deployment), an evaluator serving the run's checkpoints (Deployment), their Services, and the
# bearer token as a Secret. Render with `kubectl kustomize deploy/k8s`, apply with
# `kubectl apply -k deploy/k8s` after writing the shared secret to deploy/k8s/token.txt.
# Images: `bash deploy/build-images.sh`, then load them into the cluster's nodes (no registry
# needed: `docker save thermoloco-learner:dev | ssh NODE docker load`, or `kind load docker-image`).
# Rendered and schema-checked offline by the test suite; not run against a cluster in CI.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: thermoloco
commonLabels:
  app.kubernetes.io/part-of: thermoloco
resources:
  - namespace.yaml
  - learner.yaml
  - actor.yaml
  - evaluator.yaml
configMapGenerator:
  - name: thermoloco-train-config
    files:
      - train.toml
secretGenerator:
  - name: thermoloco-token
    files:
      - thermoloco_token=token.txt

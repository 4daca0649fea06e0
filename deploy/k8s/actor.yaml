# Actors: stateless; scale with `kubectl -n thermoloco scale deployment/actor --replicas=N`.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: actor
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: thermoloco-actor
  template:
    metadata:
      labels:
        app.kubernetes.io/name: thermoloco-actor
    spec:
      containers:
        - name: actor
          image: thermoloco-actor:dev
          imagePullPolicy: IfNotPresent
          args:
            - --learner
            - http://learner:50051
            - --token-file
            - /run/secrets/thermoloco_token
            - --envs
            - "128"
          env:
            - name: RUST_LOG
              value: info
          resources:
            requests:
              cpu: "2"
              memory: 2Gi
          volumeMounts:
            - name: token
              mountPath: /run/secrets
              readOnly: true
      volumes:
        - name: token
          secret:
            secretName: thermoloco-token

# The evaluator serves the learner's checkpoints read-only (`latest` is the run's newest). The
# checkpoints volume is ReadWriteOnce, which several pods may mount on one node: the evaluator is
# scheduled beside the learner.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: evaluator
spec:
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: thermoloco-evaluator
  template:
    metadata:
      labels:
        app.kubernetes.io/name: thermoloco-evaluator
    spec:
      affinity:
        podAffinity:
          requiredDuringSchedulingIgnoredDuringExecution:
            - labelSelector:
                matchLabels:
                  app.kubernetes.io/name: thermoloco-learner
              topologyKey: kubernetes.io/hostname
      containers:
        - name: evaluator
          image: thermoloco-evaluator:dev
          imagePullPolicy: IfNotPresent
          args:
            - --listen
            - 0.0.0.0:50052
            - --policies
            - /data/run
            - --token-file
            - /run/secrets/thermoloco_token
            - --results-dir
            - /results
            - --max-running
            - "2"
          env:
            - name: RUST_LOG
              value: info
          ports:
            - name: grpc
              containerPort: 50052
          resources:
            requests:
              cpu: "2"
              memory: 2Gi
          volumeMounts:
            - name: checkpoints
              mountPath: /data
              readOnly: true
            - name: results
              mountPath: /results
            - name: token
              mountPath: /run/secrets
              readOnly: true
      volumes:
        - name: checkpoints
          persistentVolumeClaim:
            claimName: checkpoints-learner-0
            readOnly: true
        - name: results
          emptyDir: {}
        - name: token
          secret:
            secretName: thermoloco-token
---
apiVersion: v1
kind: Service
metadata:
  name: evaluator
spec:
  selector:
    app.kubernetes.io/name: thermoloco-evaluator
  ports:
    - name: grpc
      port: 50052
      targetPort: grpc

# The learner: one replica that owns the checkpoints volume, so a restarted pod resumes from its
# last checkpoint and the actors reconnect by themselves.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: learner
spec:
  serviceName: learner
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: thermoloco-learner
  template:
    metadata:
      labels:
        app.kubernetes.io/name: thermoloco-learner
    spec:
      containers:
        - name: learner
          image: thermoloco-learner:dev
          imagePullPolicy: IfNotPresent
          args:
            - learner
            - --listen
            - 0.0.0.0:50051
            - --config
            - /config/train.toml
            - --run-dir
            - /data/run
            - --token-file
            - /run/secrets/thermoloco_token
            - --metrics-listen
            - 0.0.0.0:9100
          env:
            - name: RUST_LOG
              value: info
          ports:
            - name: grpc
              containerPort: 50051
            - name: metrics
              containerPort: 9100
          readinessProbe:
            tcpSocket:
              port: grpc
            periodSeconds: 5
          resources:
            requests:
              cpu: "2"
              memory: 4Gi
          volumeMounts:
            - name: checkpoints
              mountPath: /data
            - name: config
              mountPath: /config
              readOnly: true
            - name: token
              mountPath: /run/secrets
              readOnly: true
      volumes:
        - name: config
          configMap:
            name: thermoloco-train-config
        - name: token
          secret:
            secretName: thermoloco-token
  volumeClaimTemplates:
    - metadata:
        name: checkpoints
      spec:
        accessModes:
          - ReadWriteOnce
        resources:
          requests:
            storage: 10Gi
---
apiVersion: v1
kind: Service
metadata:
  name: learner
spec:
  selector:
    app.kubernetes.io/name: thermoloco-learner
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
    - name: metrics
      port: 9100
      targetPort: metrics

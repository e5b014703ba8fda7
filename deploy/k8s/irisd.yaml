# irisd on every node labelled iris/camera=true, with the node's cameras.
apiVersion: apps/v1
kind: DaemonSet
metadata:
  name: irisd
  labels: {app: irisd}
spec:
  selector:
    matchLabels: {app: irisd}
  template:
    metadata:
      labels: {app: irisd}
    spec:
      nodeSelector:
        iris/camera: "true"
      containers:
        - name: irisd
          image: iris/irisd:latest
          args: ["--config", "/etc/iris/irisd.yaml", "--listen", "0.0.0.0:50051", "--discover"]
          ports:
            - {containerPort: 50051, name: grpc}
          securityContext:
            privileged: true  # camera device nodes (/dev/video*, USB)
          volumeMounts:
            - {name: dev, mountPath: /dev}
            - {name: store, mountPath: /var/lib/iris}
          readinessProbe:
            grpc: {port: 50051}
          livenessProbe:
            grpc: {port: 50051}
            periodSeconds: 10
      volumes:
        - name: dev
          hostPath: {path: /dev}
        - name: store
          hostPath: {path: /var/lib/iris, type: DirectoryOrCreate}
---
apiVersion: v1
kind: Service
metadata:
  name: irisd
spec:
  selector: {app: irisd}
  ports:
    - {port: 50051, targetPort: grpc, name: grpc}

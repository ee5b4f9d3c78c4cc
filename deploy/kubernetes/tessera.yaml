# tessera on Kubernetes: the coordinator as a long-lived service in a StatefulSet (its queue of
# jobs, their journals and images on a persistent volume, so a rescheduled pod carries on every
# job), a Service in front of it (gRPC for workers and `tessera submit`, HTTP for the dashboard,
# /metrics and /healthz), the token in a Secret, and the workers as a Deployment (scale with
# `kubectl scale deploy/tessera-worker --replicas N`, or hpa.yaml); they stay between jobs. The
# image is the one deploy/container/build.sh makes; push it where your cluster pulls from and set
# `image:` below.
#
#   kubectl create secret generic tessera-token --from-literal=token=$(head -c 16 /dev/urandom | od -An -tx1 | tr -d ' \n')
#   kubectl apply -f tessera.yaml
#   kubectl port-forward svc/tessera-coordinator 7878 8080 &
#   TESSERA_TOKEN=… tessera submit scene.toml --coordinator http://127.0.0.1:7878 --spp 1024
#   open http://127.0.0.1:8080/ (the dashboard; log in with the token)
---
apiVersion: v1
kind: Service
metadata:
  name: tessera-coordinator
  labels: {app: tessera, role: coordinator}
spec:
  selector: {app: tessera, role: coordinator}
  ports:
    - name: grpc
      port: 7878
      targetPort: grpc
    - name: http
      port: 8080
      targetPort: http
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: tessera-coordinator
  labels: {app: tessera, role: coordinator}
spec:
  serviceName: tessera-coordinator
  replicas: 1
  selector:
    matchLabels: {app: tessera, role: coordinator}
  template:
    metadata:
      labels: {app: tessera, role: coordinator}
    spec:
      # SIGTERM compacts every job's journal; the next pod carries on the queue.
      terminationGracePeriodSeconds: 60
      containers:
        - name: coordinator
          image: localhost/tessera:latest
          imagePullPolicy: IfNotPresent
          args: [coordinator, --listen, "0.0.0.0:7878", --state, /state, --http, "0.0.0.0:8080"]
          env:
            - name: TESSERA_TOKEN
              valueFrom:
                secretKeyRef: {name: tessera-token, key: token}
          ports:
            - {name: grpc, containerPort: 7878}
            - {name: http, containerPort: 8080}
          # /healthz answers (without the token) while the service's state can be locked.
          readinessProbe:
            httpGet: {path: /healthz, port: http}
            periodSeconds: 5
          livenessProbe:
            httpGet: {path: /healthz, port: http}
            initialDelaySeconds: 10
            periodSeconds: 20
          resources:
            requests: {cpu: 500m, memory: 1Gi}
          volumeMounts:
            - {name: state, mountPath: /state}
  volumeClaimTemplates:
    - metadata:
        name: state
      spec:
        accessModes: [ReadWriteOnce]
        resources:
          requests:
            storage: 20Gi
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: tessera-worker
  labels: {app: tessera, role: worker}
spec:
  replicas: 3
  selector:
    matchLabels: {app: tessera, role: worker}
  template:
    metadata:
      labels: {app: tessera, role: worker}
    spec:
      # SIGTERM finishes the batches in hand (a few seconds of work) and leaves.
      terminationGracePeriodSeconds: 120
      containers:
        - name: worker
          image: localhost/tessera:latest
          imagePullPolicy: IfNotPresent
          # The default name is the pod's host name, its pid and a random suffix.
          args: [worker, --coordinator, "http://tessera-coordinator:7878"]
          env:
            - name: TESSERA_TOKEN
              valueFrom:
                secretKeyRef: {name: tessera-token, key: token}
          resources:
            # A worker uses every core it sees: give it whole cores.
            requests: {cpu: "2", memory: 2Gi}
            limits: {cpu: "2", memory: 8Gi}
          volumeMounts:
            - {name: cache, mountPath: /var/cache/tessera}
      volumes:
        - name: cache
          emptyDir: {sizeLimit: 12Gi}

# tessera on Kubernetes: the coordinator as a StatefulSet (its journal and token on a persistent
# volume, so a rescheduled pod resumes the job), a Service in front of it, the token in a Secret,
# and the workers as a Deployment (scale with `kubectl scale deploy/tessera-worker --replicas N`,
# or hpa.yaml). The image is the one deploy/container/build.sh makes; push it where your cluster
# pulls from and set `image:` below.
#
#   kubectl create secret generic tessera-token --from-literal=token=$(head -c 16 /dev/urandom | od -An -tx1 | tr -d ' \n')
#   kubectl apply -f tessera.yaml
#
# Scenes: put the scene's folder on the `tessera-scenes` volume and name its file in SCENE.
---
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: tessera-scenes
spec:
  accessModes: [ReadOnlyMany]
  resources:
    requests:
      storage: 10Gi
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
      # SIGTERM writes the current image and keeps the journal; the next pod resumes.
      terminationGracePeriodSeconds: 60
      containers:
        - name: coordinator
          image: localhost/tessera:latest
          imagePullPolicy: IfNotPresent
          args:
            - coordinator
            - /scenes/$(SCENE)
            - --listen
            - 0.0.0.0:7878
            - -o
            - /state/$(OUTPUT)
            - --spp
            - $(SPP)
          env:
            - {name: SCENE, value: cornell-box/scene.toml}
            - {name: OUTPUT, value: cornell-box.exr}
            - {name: SPP, value: "1024"}
            - name: TESSERA_TOKEN
              valueFrom:
                secretKeyRef: {name: tessera-token, key: token}
          ports:
            - {name: grpc, containerPort: 7878}
          # Until the service issue brings /healthz: the gRPC port accepting connections.
          readinessProbe:
            tcpSocket: {port: grpc}
            periodSeconds: 5
          livenessProbe:
            tcpSocket: {port: grpc}
            initialDelaySeconds: 10
            periodSeconds: 20
          resources:
            requests: {cpu: 500m, memory: 1Gi}
          volumeMounts:
            - {name: state, mountPath: /state}
            - {name: scenes, mountPath: /scenes, readOnly: true}
      volumes:
        - name: scenes
          persistentVolumeClaim: {claimName: tessera-scenes, readOnly: true}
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

# Optional: scale the workers with their CPU use (they use all of it while a job runs, and none
# between jobs, when they wait for the coordinator).
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: tessera-worker
spec:
  scaleTargetRef: {apiVersion: apps/v1, kind: Deployment, name: tessera-worker}
  minReplicas: 1
  maxReplicas: 20
  metrics:
    - type: Resource
      resource:
        name: cpu
        target: {type: Utilization, averageUtilization: 60}

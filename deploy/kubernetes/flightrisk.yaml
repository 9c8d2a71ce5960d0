# flightrisk on Kubernetes: N replicas sharing one PostgreSQL (bring your own: a managed
# database or an operator's cluster; its URL goes in the Secret). Probes: /readyz (the job
# store answers; a replica whose database is unreachable leaves the Service until it is back)
# and /healthz (the process serves). Validated in CI with kubernetes-validate.
#   kubectl create secret generic flightrisk \
#     --from-literal=database-url='postgres://flightrisk:...@postgres:5432/flightrisk' \
#     --from-literal=api-keys='key-1,key-2'
#   kubectl apply -f deploy/kubernetes/flightrisk.yaml
# The Secret below documents the keys; replace its values or delete it and create your own.
apiVersion: v1
kind: Secret
metadata:
  name: flightrisk
type: Opaque
stringData:
  database-url: postgres://flightrisk:change-me@postgres:5432/flightrisk
  api-keys: change-me
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: flightrisk
  labels:
    app.kubernetes.io/name: flightrisk
spec:
  replicas: 3
  selector:
    matchLabels:
      app.kubernetes.io/name: flightrisk
  template:
    metadata:
      labels:
        app.kubernetes.io/name: flightrisk
    spec:
      # A stopping replica re-queues its jobs and drains requests within
      # FLIGHTRISK_SHUTDOWN_DEADLINE_S (30 s by default).
      terminationGracePeriodSeconds: 45
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
      containers:
        - name: flightrisk
          image: flightrisk:latest
          imagePullPolicy: IfNotPresent
          args: ["serve"]
          ports:
            - name: http
              containerPort: 8080
          env:
            - name: FLIGHTRISK_DB
              valueFrom:
                secretKeyRef:
                  name: flightrisk
                  key: database-url
            - name: FLIGHTRISK_API_KEYS
              valueFrom:
                secretKeyRef:
                  name: flightrisk
                  key: api-keys
            - name: FLIGHTRISK_JOB_WORKERS
              value: "1"
            - name: FLIGHTRISK_DB_POOL_SIZE
              value: "8"
            - name: FLIGHTRISK_THREADS
              value: "2"
          readinessProbe:
            httpGet:
              path: /readyz
              port: http
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 2
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
            initialDelaySeconds: 10
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
          resources:
            requests:
              cpu: "2"
              memory: 512Mi
            limits:
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
---
apiVersion: v1
kind: Service
metadata:
  name: flightrisk
spec:
  selector:
    app.kubernetes.io/name: flightrisk
  ports:
    - name: http
      port: 80
      targetPort: http

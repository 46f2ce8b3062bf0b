# The run's zenoh router and its Service. router.json5 names its password dictionary by
# absolute path, so make the access directory where the pod mounts it:
#   swarm-launch access init spread.toml --run field1 --listen tcp/fluidswarm-router:7447 \
#       --out /etc/fluidswarm/access
#   kubectl create secret generic fluidswarm-router \
#       --from-file=/etc/fluidswarm/access/manifest.json \
#       --from-file=/etc/fluidswarm/access/router.json5 \
#       --from-file=/etc/fluidswarm/access/passwords.txt
# The init container makes it private (0700/0600), as swarm-launch requires.
# Not run in CI (docs/deployment.md).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: fluidswarm-router
  labels: { app: fluidswarm, component: router }
spec:
  replicas: 1
  selector:
    matchLabels: { app: fluidswarm, component: router }
  template:
    metadata:
      labels: { app: fluidswarm, component: router }
    spec:
      initContainers:
        - name: private-access
          image: registry.example/fluidswarm:latest
          command: ["/bin/sh", "-c"]
          args:
            - umask 077 && cp /secret/* /etc/fluidswarm/access/ && chmod 700 /etc/fluidswarm/access
          volumeMounts:
            - { name: secret, mountPath: /secret, readOnly: true }
            - { name: access, mountPath: /etc/fluidswarm/access }
      containers:
        - name: router
          image: registry.example/fluidswarm:latest
          args: ["swarm-launch", "router", "--access", "/etc/fluidswarm/access",
                 "--listen", "tcp/0.0.0.0:7447"]
          ports:
            - { name: zenoh, containerPort: 7447, protocol: TCP }
          volumeMounts:
            - { name: access, mountPath: /etc/fluidswarm/access }
      volumes:
        - name: secret
          secret: { secretName: fluidswarm-router, defaultMode: 0400 }
        - name: access
          emptyDir: { medium: Memory }
---
apiVersion: v1
kind: Service
metadata:
  name: fluidswarm-router
spec:
  selector: { app: fluidswarm, component: router }
  ports:
    - { name: zenoh, port: 7447, targetPort: 7447, protocol: TCP }

# One pod per robot; the pod's ordinal is the robot id (fluidswarm-robot-0 runs robot 0).
# The Secret fluidswarm-bundle holds, flat, a bundle's manifest.json and robot-<id>.json5
# of every robot (`swarm-launch access bundle access --ids 0-19 --connect
# tcp/fluidswarm-router:7447 --out b`, then `kubectl create secret generic
# fluidswarm-bundle --from-file=b/manifest.json --from-file=b/robots/`). The init
# container gives each pod a private bundle of its own robot only, as swarm-launch
# requires (0700 directory, 0600 files); then `swarm-launch robots --ids <ordinal>`.
# `podManagementPolicy: Parallel` starts them together; world-sim waits `join_timeout_s`.
# Not run in CI (docs/deployment.md).
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: fluidswarm-robot
  labels: { app: fluidswarm, component: robot }
spec:
  serviceName: fluidswarm-robot
  replicas: 20
  podManagementPolicy: Parallel
  selector:
    matchLabels: { app: fluidswarm, component: robot }
  template:
    metadata:
      labels: { app: fluidswarm, component: robot }
    spec:
      # A robot that left on world/end is done; the run does not restart it.
      restartPolicy: Always
      terminationGracePeriodSeconds: 10
      initContainers:
        - name: own-bundle
          image: registry.example/fluidswarm:latest
          env:
            - name: POD_NAME
              valueFrom: { fieldRef: { fieldPath: metadata.name } }
          command: ["/bin/sh", "-c"]
          args:
            - id="${POD_NAME##*-}" && umask 077 && mkdir -p /bundle/robots
              && cp /secret/manifest.json /bundle/
              && cp "/secret/robot-$id.json5" /bundle/robots/
              && chmod 700 /bundle /bundle/robots
          volumeMounts:
            - { name: secret, mountPath: /secret, readOnly: true }
            - { name: bundle, mountPath: /bundle }
      containers:
        - name: robot
          image: registry.example/fluidswarm:latest
          env:
            - name: POD_NAME
              valueFrom: { fieldRef: { fieldPath: metadata.name } }
          command: ["/bin/sh", "-c"]
          # fluidswarm-robot-17 → robot 17.
          args:
            - exec swarm-launch robots /etc/fluidswarm/spread.toml --ids "${POD_NAME##*-}"
              --connect tcp/fluidswarm-router:7447 --access /etc/fluidswarm/bundle
              --out /tmp/fluidswarm --quiet
          volumeMounts:
            - { name: bundle, mountPath: /etc/fluidswarm/bundle }
            - { name: scenario, mountPath: /etc/fluidswarm/spread.toml, subPath: spread.toml }
      volumes:
        - name: secret
          secret: { secretName: fluidswarm-bundle, defaultMode: 0400 }
        - name: bundle
          emptyDir: { medium: Memory }
        - name: scenario
          configMap: { name: fluidswarm-scenario }

# A sharded vfaug run as a Kubernetes Indexed Job: pod i generates shard i of `completions`
# (vfaug reads JOB_COMPLETION_INDEX and VFAUG_SHARD_COUNT, which must equal `completions`) into
# the shared volume; then vfaug-merge.yaml merges them. See deploy/README.md.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: vfaug-data
spec:
  accessModes: [ReadWriteMany]
  resources:
    requests:
      storage: 10Gi
---
apiVersion: v1
kind: ConfigMap
metadata:
  name: vfaug-job
data:
  # The run's configuration (every field optional; `vfaug default-config` prints them all).
  job.toml: |
    [run]
    seed = 0
    [dataset]
    demos = 200
    rollouts = 500
---
apiVersion: batch/v1
kind: Job
metadata:
  name: vfaug-shards
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimitPerIndex: 2
  maxFailedIndexes: 0
  template:
    metadata:
      labels:
        app: vfaug-shard
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: ghcr.io/example/vfaug:latest
          command: [vfaug]
          args:
            - generate
            - --config=/etc/vfaug/job.toml
            - --out=/data/run/shard-$(JOB_COMPLETION_INDEX)
            - --workers=4
            - --force
            - --quiet
            - --json
          env:
            - name: VFAUG_SHARD_COUNT
              value: "8"
          resources:
            requests:
              cpu: "4"
              memory: 2Gi
            limits:
              # The /dev/shm emptyDir below is memory and counts against this limit.
              memory: 3Gi
          volumeMounts:
            - name: data
              mountPath: /data
            - name: job
              mountPath: /etc/vfaug
              readOnly: true
            # iceoryx2 keeps the pool's channels in /dev/shm; a container's default 64 MB
            # shows up as SIGBUS, not as an error. 4 workers used 2.5 MB (measured); 256 MiB is headroom.
            - name: dshm
              mountPath: /dev/shm
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: vfaug-data
        - name: job
          configMap:
            name: vfaug-job
        - name: dshm
          emptyDir:
            medium: Memory
            sizeLimit: 256Mi

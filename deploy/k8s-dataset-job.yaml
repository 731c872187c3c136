# Oracle training data on a Kubernetes cluster: one pod per shard (an Indexed Job).
# Each pod runs `lgrhp dataset generate --shard env:N`, which reads its index from
# JOB_COMPLETION_INDEX, and writes DIR/parts/*.json and its shard's data set to the shared volume.
# Afterwards, merge the shards (one pod or a laptop with the volume mounted):
#   lgrhp dataset merge --out /data/cs1 /data/cs1-shard-*
# Set SHARDS in both `completions` and the --shard argument. A failed pod is retried and resumes:
# the terrains it already finished are skipped. Check the command first (it writes nothing):
#   docker run --rm -e JOB_COMPLETION_INDEX=0 lgrhp:latest lgrhp dataset generate ... --dry-run
# crates/cli/tests/deploy.rs runs this manifest's command against the image's layout and the CLI.
apiVersion: batch/v1
kind: Job
metadata:
  name: lgrhp-dataset-cs1
spec:
  completionMode: Indexed
  completions: 8          # SHARDS
  parallelism: 8
  backoffLimitPerIndex: 3
  template:
    spec:
      restartPolicy: Never
      # the image's user (Dockerfile); fsGroup lets it write to the shared volume
      securityContext: {runAsUser: 10001, runAsGroup: 10001, fsGroup: 10001}
      containers:
        - name: rollouts
          image: lgrhp:latest         # built from the repository's Dockerfile
          command: ["sh", "-c"]
          args:
            - >-
              lgrhp dataset generate --terrains /app/terrains/cs1/manifest.json
              --shard env:8 --jobs 2 --quiet
              --out /data/cs1-shard-$JOB_COMPLETION_INDEX
          resources:
            requests: {cpu: "2", memory: "2Gi"}
            limits: {cpu: "2", memory: "4Gi"}
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: lgrhp-data     # a ReadWriteMany claim shared by the pods

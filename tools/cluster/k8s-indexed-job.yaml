# A Monte Carlo batch of balloon-sitl as a Kubernetes Indexed Job: one pod per shard,
# `--shard $JOB_COMPLETION_INDEX/10` (the index is 0-based, as `--shard` is), each writing
# to /out/shard-<index> on a shared volume (docs/performance.md, "Batches on a cluster").
# When all 10 completions succeeded, merge them (the second Job below, or by hand):
#   balloon-sitl merge /out/shard-0 ... /out/shard-9 --out /out/merged
#
#   kubectl apply -f tools/cluster/k8s-indexed-job.yaml      # the shards
#   kubectl wait --for=condition=complete job/balloon-batch --timeout=2h
#   kubectl apply -f tools/cluster/k8s-merge-job.yaml        # the merge
#
# The image holds the repository at /repo with the release binary built
# (cargo build --release -p balloon-sitl); `balloon-batch-out` is a ReadWriteMany claim.
# The shard count appears three times below (completions, parallelism may be smaller,
# and the --shard denominator): keep them equal.
apiVersion: batch/v1
kind: Job
metadata:
  name: balloon-batch
spec:
  completionMode: Indexed
  completions: 10
  parallelism: 10
  backoffLimitPerIndex: 1
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: registry.example.org/balloon-autopilot:latest
          workingDir: /repo
          resources:
            requests: { cpu: "4", memory: 2Gi }
            limits: { cpu: "4", memory: 4Gi }
          command: ["/bin/sh", "-c"]
          args:
            - >-
              exec target/release/balloon-sitl mission/profile_event.waypoints --in-process
              --config sim/configs/constant_sun.toml --max-time 40000
              --batch 1000 --seed 7001 --jobs 4
              --shard "${JOB_COMPLETION_INDEX}/10" --no-plots
              --out "/out/shard-${JOB_COMPLETION_INDEX}"
          volumeMounts:
            - { name: out, mountPath: /out }
      volumes:
        - name: out
          persistentVolumeClaim: { claimName: balloon-batch-out }

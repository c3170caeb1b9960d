# The merge of the shards of tools/cluster/k8s-indexed-job.yaml: run it once that Job is
# complete (kubectl wait --for=condition=complete job/balloon-batch). It refuses a missing
# or duplicated shard and shards of different batches, naming what differs.
apiVersion: batch/v1
kind: Job
metadata:
  name: balloon-batch-merge
spec:
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: registry.example.org/balloon-autopilot:latest
          workingDir: /repo
          command: ["/bin/sh", "-c"]
          args:
            - >-
              exec target/release/balloon-sitl merge $(seq -f '/out/shard-%g' 0 9) --out /out/merged
          volumeMounts:
            - { name: out, mountPath: /out }
      volumes:
        - name: out
          persistentVolumeClaim: { claimName: balloon-batch-out }
